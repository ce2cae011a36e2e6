// Writes the bytes of one real session with the firmware core on the host tests' simulated
// hardware, as seeds of the fuzz corpora (fuzz/make-seeds): argv[1] gets what the host sent
// (HELLO, the configuration, 20 SETPOINTS at 25 Hz, FAULT_ACK, BRAKE), argv[2] what the
// board answered (READY, ACKs, TELEMETRY).
#include <cstdio>
#include <vector>

#include "fake_board.h"

namespace {

std::vector<uint8_t> host;
std::vector<uint8_t> board;

/// Moves the bytes queued for the board into `host`'s record (the board reads them as it runs).
void record_host(pcrtest::Sim &sim) { host.insert(host.end(), sim.hw.rx.begin(), sim.hw.rx.end()); }

void run(pcrtest::Sim &sim, double ms) {
    sim.run_ms(ms);
    board.insert(board.end(), sim.hw.tx.begin(), sim.hw.tx.end());
    sim.hw.tx.clear();
}

bool write(const char *path, const std::vector<uint8_t> &bytes) {
    std::FILE *f = std::fopen(path, "wb");
    if (!f) return false;
    bool ok = std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
    return std::fclose(f) == 0 && ok;
}

}  // namespace

int main(int argc, char **argv) {
    if (argc != 3) {
        std::fprintf(stderr, "usage: session_stream HOST_OUT BOARD_OUT\n");
        return 2;
    }
    pcrtest::Sim sim;
    sim.boot();
    sim.send_hello(0x8A3C5E71u);
    sim.send_board_config(sim.board.config().board);
    for (uint8_t i = 0; i < pcr::kActuatorCount; ++i) sim.send_config(sim.board.config().actuators[i]);
    record_host(sim);
    run(sim, 5);
    int32_t targets[pcr::kActuatorCount];
    for (int k = 0; k < 20; ++k) {
        for (uint8_t i = 0; i < pcr::kActuatorCount; ++i) targets[i] = (i < 6 ? 1000 : 5000) + 40 * k;
        sim.send_setpoints(targets);
        record_host(sim);
        run(sim, 40);
    }
    sim.send_fault_ack(0xFFFF);
    sim.send_brake();
    record_host(sim);
    run(sim, 10);
    if (!write(argv[1], host) || !write(argv[2], board)) {
        std::perror("session_stream");
        return 1;
    }
    return 0;
}
