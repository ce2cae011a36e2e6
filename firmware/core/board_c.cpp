// The C API of board.h, for hosts that are not C++ (the Rust emulator binds to it).
#include <new>

#include "board.h"

struct pcr_board {
    pcr::Board board;
};

extern "C" {

size_t pcr_board_storage_size(void) { return sizeof(pcr_board); }

size_t pcr_board_storage_align(void) { return alignof(pcr_board); }

pcr_board *pcr_board_init(void *storage, const pcr_hal *hal) {
    pcr_board *b = new (storage) pcr_board;
    b->board.init(hal);
    return b;
}

void pcr_board_poll(pcr_board *board) { board->board.poll(); }

uint8_t pcr_board_state(const pcr_board *board) { return uint8_t(board->board.state()); }

uint16_t pcr_board_faults(const pcr_board *board) { return board->board.faults(); }

}
