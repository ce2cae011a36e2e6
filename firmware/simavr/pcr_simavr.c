/*
 * pcr_simavr.c - the real actuator-board firmware (the Mega 2560 ELF) in
 * simavr 1.6, with its peripherals: UART0 on a pseudo-terminal (uart_pty,
 * plus a symlink of our choice), three Motor Shields on TWI, ten actuator
 * potentiometers on the ADC, and the same plant model as the native
 * emulator (firmware/plant), stepped on a cycle timer.
 *
 *   pcr-simavr --elf FILE --plant FILE [--link PATH] [--mcu NAME] [--freq HZ]
 *              [--parent-pid PID]
 *
 * Prints "link: <path>" as its first stdout line once the pty is ready, then
 * runs paced to wall time until SIGINT/SIGTERM/SIGHUP, and removes its --link.
 * SIGUSR1 resets the AVR (the reset pin: fresh READY, firmware state lost;
 * plant and shields keep theirs).  With --parent-pid (the Rust side always
 * passes its own pid) it also stops when that parent dies, however it dies:
 * the kernel sends SIGTERM (PR_SET_PDEATHSIG), and a parent that died before
 * that was set up is caught by getppid() no longer being PID.
 *
 * The plant file holds "key = value" lines (pcr_plant_load_file); the Rust
 * emulator writes it from the same [plant] configuration it uses natively.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <sys/stat.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <simavr/parts/uart_pty.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_cycle_timers.h>
#include <simavr/sim_elf.h>

#include "board_io.h"

typedef struct options {
    const char *elf;
    const char *plant;
    const char *link;
    const char *mcu;
    unsigned long frequency;
    long parent_pid; /* 0: none given */
} options;

static volatile sig_atomic_t quit_requested;
static volatile sig_atomic_t reset_requested;

static void on_quit(int sig) {
    (void)sig;
    quit_requested = 1;
}

static void on_reset(int sig) {
    (void)sig;
    reset_requested = 1;
}

static void usage(void) {
    fprintf(stderr,
            "usage: pcr-simavr --elf FILE --plant FILE [--link PATH] [--mcu atmega2560]"
            " [--freq 16000000] [--parent-pid PID]\n");
}

static int parse_args(int argc, char **argv, options *o) {
    o->mcu = "atmega2560";
    o->frequency = 16000000UL;
    for (int i = 1; i < argc; ++i) {
        const char *value = i + 1 < argc ? argv[i + 1] : NULL;
        if (value == NULL) return -1;
        if (strcmp(argv[i], "--elf") == 0) {
            o->elf = value;
        } else if (strcmp(argv[i], "--plant") == 0) {
            o->plant = value;
        } else if (strcmp(argv[i], "--link") == 0) {
            o->link = value;
        } else if (strcmp(argv[i], "--mcu") == 0) {
            o->mcu = value;
        } else if (strcmp(argv[i], "--freq") == 0) {
            char *end = NULL;
            o->frequency = strtoul(value, &end, 10);
            if (end == value || *end != '\0' || o->frequency == 0) return -1;
        } else if (strcmp(argv[i], "--parent-pid") == 0) {
            char *end = NULL;
            o->parent_pid = strtol(value, &end, 10);
            if (end == value || *end != '\0' || o->parent_pid <= 0) return -1;
        } else {
            return -1;
        }
        ++i;
    }
    return o->elf != NULL && o->plant != NULL ? 0 : -1;
}

/* ---- pacing: board time locked to wall time ------------------------------ */

static struct timespec wall_start;

static double wall_s(void) {
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)(now.tv_sec - wall_start.tv_sec) + 1e-9 * (double)(now.tv_nsec - wall_start.tv_nsec);
}

/* Board time the simulation fell behind and will not make up (seconds). */
static double given_up_s;
/* Lag beyond which the simulation skips ahead instead of racing to catch up. */
#define MAX_LAG_S 0.02

/*
 * Wait until wall time reaches the board time of `cycle`: board time never
 * runs ahead of wall time.  When the host could not keep up, the lag beyond
 * MAX_LAG_S is given up rather than made good by running faster than real
 * time (which would, e.g., let the watchdog fire early in wall time).
 */
static void pace_to(avr_t *avr, avr_cycle_count_t cycle) {
    double ahead = (double)cycle / (double)avr->frequency - (wall_s() - given_up_s);
    if (ahead < -MAX_LAG_S) given_up_s += -ahead - MAX_LAG_S;
    if (ahead > 100e-6) {
        struct timespec nap = {(time_t)ahead, (long)((ahead - (double)(time_t)ahead) * 1e9)};
        nanosleep(&nap, NULL);
    }
}

/* Replaces simavr's raw sleep: an idle AVR costs no CPU until its next event is due. */
static void paced_sleep(avr_t *avr, avr_cycle_count_t how_long) { pace_to(avr, avr->cycle + how_long); }

/* ---- the pty ---------------------------------------------------------------- */

/*
 * uart_pty's thread reads the master without checking for errors: with no
 * slave open, read() fails with EIO and it would feed garbage to the UART.
 * Holding the slave open ourselves (in raw mode, so no line discipline ever
 * touches a frame) keeps the master healthy whether or not a client is there.
 */
static int hold_slave_raw(const char *slave) {
    int fd = open(slave, O_RDWR | O_NOCTTY);
    if (fd < 0) return -1;
    struct termios t;
    if (tcgetattr(fd, &t) == 0) {
        cfmakeraw(&t);
        tcsetattr(fd, TCSANOW, &t);
    }
    return fd;
}

static int make_link(const char *target, const char *link) {
    struct stat st;
    if (lstat(link, &st) == 0) {
        if (!S_ISLNK(st.st_mode)) {
            fprintf(stderr, "pcr-simavr: %s exists and is not a symlink\n", link);
            return -1;
        }
        unlink(link);
    }
    if (symlink(target, link) != 0) {
        fprintf(stderr, "pcr-simavr: symlink %s: %s\n", link, strerror(errno));
        return -1;
    }
    return 0;
}

/* uart_pty_connect also points /tmp/simavr-uart0 at the pty: ours is --link. */
static void drop_default_link(const char *slave) {
    char target[256];
    ssize_t n = readlink("/tmp/simavr-uart0", target, sizeof(target) - 1);
    if (n <= 0) return;
    target[n] = '\0';
    if (strcmp(target, slave) == 0) unlink("/tmp/simavr-uart0");
}

/* ---- the hardware watchdog, on stderr ------------------------------------------ */

/*
 * One stderr line whenever the firmware arms, re-times or disarms the AVR watchdog, and
 * one per AVR reset, e.g.
 *   pcr-simavr: hardware watchdog armed, timeout 128 ms (WDTCSR 0x0b)
 * (WDTO_120MS is the 16 ms << 3 = 128 ms setting of the nominal 128 kHz oscillator).
 */
static void report_watchdog(const board_io *io) {
    static int known;
    static board_watchdog last;
    static unsigned resets_seen;
    board_watchdog now = board_io_watchdog(io);
    if (io->resets != resets_seen) {
        resets_seen = io->resets;
        fprintf(stderr, "pcr-simavr: AVR reset (%u since start)\n", resets_seen);
    }
    if (known && now.wdtcsr == last.wdtcsr) return;
    known = 1;
    last = now;
    if (now.armed) {
        fprintf(stderr, "pcr-simavr: hardware watchdog armed, timeout %u ms (WDTCSR 0x%02x)\n", now.timeout_ms,
                now.wdtcsr);
    } else {
        fprintf(stderr, "pcr-simavr: hardware watchdog off (WDTCSR 0x%02x)\n", now.wdtcsr);
    }
}

/* ---- the parent's death ---------------------------------------------------------- */

/*
 * Ask for SIGTERM (a normal quit) when the parent dies, then check that it has
 * not died already: a parent killed between fork() and prctl() sends nothing,
 * and we would have been re-parented (getppid() != parent).  Returns 0 when
 * the parent is alive and watched.
 */
static int follow_parent(pid_t parent) {
    if (prctl(PR_SET_PDEATHSIG, SIGTERM) != 0) {
        fprintf(stderr, "pcr-simavr: prctl(PR_SET_PDEATHSIG): %s\n", strerror(errno));
        return -1;
    }
    if (getppid() != parent) {
        fprintf(stderr, "pcr-simavr: parent %ld is gone: not starting\n", (long)parent);
        return -1;
    }
    return 0;
}

/* ---- main --------------------------------------------------------------------- */

static avr_t *load_avr(const options *o) {
    elf_firmware_t firmware;
    memset(&firmware, 0, sizeof(firmware));
    if (elf_read_firmware(o->elf, &firmware) != 0) {
        fprintf(stderr, "pcr-simavr: cannot read ELF %s\n", o->elf);
        return NULL;
    }
    avr_t *avr = avr_make_mcu_by_name(o->mcu);
    if (avr == NULL) {
        fprintf(stderr, "pcr-simavr: simavr does not know the MCU %s\n", o->mcu);
        return NULL;
    }
    avr_init(avr);
    avr->frequency = (uint32_t)o->frequency;
    avr_load_firmware(avr, &firmware);
    avr->frequency = (uint32_t)o->frequency;
    avr->log = LOG_ERROR;
    avr->sleep = paced_sleep;
    return avr;
}

static void install_signals(void) {
    struct sigaction quit;
    memset(&quit, 0, sizeof(quit));
    quit.sa_handler = on_quit;
    sigaction(SIGINT, &quit, NULL);
    sigaction(SIGTERM, &quit, NULL);
    sigaction(SIGHUP, &quit, NULL);
    struct sigaction reset = quit;
    reset.sa_handler = on_reset;
    sigaction(SIGUSR1, &reset, NULL);
}

int main(int argc, char **argv) {
    options o;
    memset(&o, 0, sizeof(o));
    if (parse_args(argc, argv, &o) != 0) {
        usage();
        return 2;
    }
    /* Before anything that takes time: a quit or the parent's death from here on is seen. */
    install_signals();
    if (o.parent_pid != 0 && follow_parent((pid_t)o.parent_pid) != 0) return 1;
    /* simavr and uart_pty chat on stdout; keep stdout for our link line only. */
    FILE *announce = fdopen(dup(STDOUT_FILENO), "w");
    if (announce == NULL || dup2(STDERR_FILENO, STDOUT_FILENO) < 0) {
        fprintf(stderr, "pcr-simavr: cannot set up stdout\n");
        return 1;
    }
    static pcr_plant_params params;
    int rc = pcr_plant_load_file(&params, o.plant);
    if (rc != PCR_PLANT_OK) {
        fprintf(stderr, "pcr-simavr: plant file %s rejected (code %d)\n", o.plant, rc);
        return 2;
    }
    avr_t *avr = load_avr(&o);
    if (avr == NULL) return 1;
    static board_io io;
    if (board_io_attach(&io, avr, &params) != 0) return 1;

    static uart_pty_t pty;
    uart_pty_init(avr, &pty);
    uart_pty_connect(&pty, '0');
    const char *slave = pty.pty.slavename;
    drop_default_link(slave);
    if (hold_slave_raw(slave) < 0) {
        fprintf(stderr, "pcr-simavr: cannot open %s: %s\n", slave, strerror(errno));
        return 1;
    }
    if (o.link != NULL && make_link(slave, o.link) != 0) return 1;
    fprintf(announce, "link: %s\n", o.link != NULL ? o.link : slave);
    fflush(announce);

    clock_gettime(CLOCK_MONOTONIC, &wall_start);
    int status = 0;
    for (unsigned long n = 0; !quit_requested; ++n) {
        int state = avr_run(avr);
        if (state == cpu_Done || state == cpu_Crashed) {
            fprintf(stderr, "pcr-simavr: the AVR stopped (state %d)\n", state);
            status = 1;
            break;
        }
        if ((n & 0x3FF) == 0) {
            pace_to(avr, avr->cycle);
            report_watchdog(&io);
        }
        if (reset_requested) {
            reset_requested = 0;
            avr_reset(avr); /* the plant restarts in board_io's reset hook */
        }
    }
    if (o.link != NULL) unlink(o.link);
    fflush(announce);
    /* uart_pty_stop() can hang in pthread_join: leave without it. */
    _exit(status);
}
