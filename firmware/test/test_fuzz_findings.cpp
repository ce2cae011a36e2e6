// Regression tests of what the coverage-guided fuzz targets (firmware/fuzz, docs/fuzzing.md)
// found; each reproducer is also in firmware/fuzz/corpus.
#include "check.h"
#include "fake_board.h"

using namespace pcrtest;

TEST(a_settled_follower_is_never_driven_beyond_its_own_max_duty) {
    // fuzz_board, firmware/fuzz/corpus/fuzz_board/follower-over-max-duty: cable 7 follows
    // cable 6 with max_duty 1024; cable 6 drives at full duty towards a far target while
    // cable 7 holds its place relative to it (settled), so the leader's 4095 went to cable
    // 7's motor unclamped.
    Sim sim;
    sim.boot();
    pcr::PositioningConfig p = sim.board.config().positioning[7];
    p.follows = 6;
    sim.send_positioning(p);
    pcr::ActuatorConfig c = sim.board.config().actuators[7];
    c.max_duty = 1024;
    sim.send_config(c);
    sim.run_ms(5);
    sim.start_session(1, pcr::kMaxStepLimitUm);
    int32_t targets[pcr::kActuatorCount] = {1000, 1000, 1000, 1000, 1000, 1000, 40000, 40000, 5000, 5000};
    sim.send_setpoints(targets);
    int over = 0;
    for (int ms = 0; ms < 100; ++ms) {
        sim.run_ms(1);
        int duty = sim.hw.motor_duty(sim.board.config().actuators[7].motor);
        if (duty > 1024 || duty < -1024) ++over;
    }
    CHECK_EQ(int(sim.board.state()), pcr::kStateRunning);
    CHECK(sim.hw.motor_duty(sim.board.config().actuators[6].motor) > 1024);  // the leader drives hard
    CHECK_EQ(over, 0);
}
