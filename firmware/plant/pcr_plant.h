/*
 * pcr_plant.h - the simulated actuator plant of the PCR actuator board.
 *
 * One plant model, two users: the native emulated board (crates/pcr-board,
 * compiled with the `cc` crate) and the simavr host program
 * (firmware/simavr).  Both link this C99 code, so the emulated actuators
 * behave the same whether the firmware runs natively or as the real AVR
 * binary.
 *
 * Per actuator: a DC-motor lead screw whose speed is proportional to the
 * duty cycle (linear torque-speed curve: no-load speed at full duty, zero
 * speed at the stall force), a first-order speed lag, static friction below
 * a start duty, mechanical backlash between the motor-driven nut and the
 * output rod, end stops at both stroke ends, and a feedback potentiometer on
 * the rod with linearity error and seeded Gaussian noise, quantized by a
 * 10-bit ADC.  Gripper jaws: jaw angle from the two cable positions around
 * a capstan pulley.  Deterministic: fixed time step, seeded noise.
 *
 * Every number comes from pcr_plant_params (filled from configuration);
 * nothing about the Firgelli L12 is a constant here.  SI units throughout
 * (m, s, N, rad); potentiometer voltages in millivolts, as simavr's ADC
 * takes them.
 */
#ifndef PCR_PLANT_H
#define PCR_PLANT_H

#include <stdint.h>
#include <stdio.h>

#include "pcr_hx711.h"
#include "pcr_motor_shield.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Most actuators one plant holds (the board drives ten). */
#define PCR_PLANT_MAX_ACTUATORS 16
/** Most gripper jaws one plant holds (the gripper has two). */
#define PCR_PLANT_MAX_JAWS 4

/** Parameters of one lead-screw actuator with potentiometer feedback. */
typedef struct pcr_actuator_params {
    double stroke_m;           /**< travel between the two end stops */
    double no_load_speed_m_s;  /**< rod speed at full duty and no load */
    double stall_force_n;      /**< opposing force that stops the rod at full duty */
    double start_duty;         /**< |duty| at or below this moves nothing (static friction), 0..1 */
    double time_constant_s;    /**< first-order lag of the speed behind its target, 0 = none */
    double backlash_m;         /**< total play between the nut and the output rod */
    double pot_low_mv;         /**< wiper voltage with the rod at 0 (retracted end stop) */
    double pot_high_mv;        /**< wiper voltage with the rod at full stroke */
    double pot_linearity;      /**< peak linearity error as a fraction of the wiper span */
    double pot_noise_mv;       /**< standard deviation of the wiper noise */
    double initial_position_m; /**< rod position at start and after a plant reset */
    double speed_scale;        /**< 1 nominal; below 1 a slow (worn, weak) actuator */
    int32_t stuck;             /**< nonzero: the rod is jammed and never moves */
    int32_t shield;            /**< wiring: index of the Motor Shield driving it (0 = 0x60) */
    int32_t motor;             /**< wiring: motor terminal on that shield, 1..4 (M1..M4) */
    int32_t motor_reversed;    /**< wiring: nonzero: the motor's leads are crossed, the rod runs against the duty */
    int32_t pot_open;          /**< nonzero: the wiper wire is open, the pot reads 0 V (a rail) */
    int32_t cell_fitted;       /**< nonzero: a load cell (HX711) under the rod, wired as follows */
    int32_t cell_dout_pin;     /**< ... the Arduino pin of its DOUT */
    int32_t cell_sck_pin;      /**< ... and of its PD_SCK */
    double cell_counts_per_n;  /**< ... its counts per newton at gain 128 */
    double cell_offset_counts; /**< ... its counts at no force */
    double initial_load_n;     /**< external force on the rod at start, positive opposes extension */
} pcr_actuator_params;

/**
 * One jaw: a Kevlar cable wound around the jaw's capstan pulley, its two
 * ends pulled by two cable actuators.  Each cable runs through a tube leg,
 * so what turns the pulley is the cable position relative to that leg's
 * position (the seed's Sec. 3.8.2: a cable must follow its leg to keep the
 * jaw still).  Leg index -1 means "not routed through a leg".
 */
typedef struct pcr_jaw_params {
    int32_t cable_a;           /**< actuator index of the cable end that opens the jaw */
    int32_t cable_b;           /**< actuator index of the other cable end */
    int32_t leg_a;             /**< leg the cable_a end runs through, or -1 */
    int32_t leg_b;             /**< leg the cable_b end runs through, or -1 */
    double pulley_diameter_m;  /**< effective capstan diameter (pulley plus thread) */
} pcr_jaw_params;

/** Parameters of the whole plant. */
typedef struct pcr_plant_params {
    int32_t actuator_count;    /**< actuators in use, 1..PCR_PLANT_MAX_ACTUATORS */
    int32_t jaw_count;         /**< jaws in use, 0..PCR_PLANT_MAX_JAWS */
    double step_s;             /**< fixed integration step */
    double adc_reference_mv;   /**< ADC reference (AVcc), 1023 counts just below it */
    uint64_t seed;             /**< seed of the potentiometer noise */
    double cell_rate_sps;      /**< conversions per second of every load cell (HX711 RATE pin) */
    pcr_actuator_params actuator[PCR_PLANT_MAX_ACTUATORS]; /**< per actuator */
    pcr_jaw_params jaw[PCR_PLANT_MAX_JAWS];                /**< per jaw */
} pcr_plant_params;

/** State of one actuator. */
typedef struct pcr_actuator_state {
    double nut_m;      /**< position of the motor-driven nut */
    double rod_m;      /**< position of the output rod (what the pot and the load see) */
    double speed_m_s;  /**< nut speed */
    double duty;       /**< commanded duty, -1..1 (positive extends) */
    double load_n;     /**< external force on the rod, positive opposes extension */
} pcr_actuator_state;

/** The plant: parameters, state, time and noise generator. */
typedef struct pcr_plant {
    pcr_plant_params params;                          /**< as validated at init */
    pcr_actuator_state actuator[PCR_PLANT_MAX_ACTUATORS]; /**< per actuator */
    double jaw_reference_m[PCR_PLANT_MAX_JAWS];       /**< differential cable offset at zero angle */
    pcr_hx711 cell[PCR_PLANT_MAX_ACTUATORS];          /**< load cells (cell_fitted) */
    int32_t cell_silent[PCR_PLANT_MAX_ACTUATORS];     /**< nonzero: that cell's DOUT stays high */
    uint64_t rng;                                     /**< noise generator state */
    uint64_t steps;                                   /**< steps taken since init */
} pcr_plant;

/** Result codes (0 = success). */
enum {
    PCR_PLANT_OK = 0,
    PCR_PLANT_BAD_COUNT = -1,     /**< actuator or jaw count out of range */
    PCR_PLANT_BAD_ACTUATOR = -2,  /**< an actuator parameter is out of range */
    PCR_PLANT_BAD_JAW = -3,       /**< a jaw references a missing actuator/leg or has no pulley */
    PCR_PLANT_BAD_GLOBAL = -4,    /**< step or ADC reference not positive */
    PCR_PLANT_BAD_KEY = -5,       /**< unknown parameter key or index */
    PCR_PLANT_BAD_VALUE = -6,     /**< value does not parse */
    PCR_PLANT_IO = -7             /**< file could not be read or written */
};

/** sizeof(pcr_plant_params), so foreign mirrors can check their layout. */
size_t pcr_plant_params_size(void);
/** sizeof(pcr_plant), so foreign code can allocate it opaquely. */
size_t pcr_plant_size(void);

/** Check parameters; PCR_PLANT_OK or the code of the first problem. */
int pcr_plant_validate(const pcr_plant_params *params);

/**
 * Validate the parameters and start the plant: every rod at its initial
 * position, at rest, no load, jaw references taken from the initial
 * cable positions (so every jaw angle starts at 0).  On error the plant is
 * left untouched.
 */
int pcr_plant_init(pcr_plant *plant, const pcr_plant_params *params);

/** Allocate and init a plant (for foreign callers); NULL with *rc set on error. */
pcr_plant *pcr_plant_create(const pcr_plant_params *params, int *rc);
/** Free a plant from pcr_plant_create (NULL is fine). */
void pcr_plant_destroy(pcr_plant *plant);

/** Command a duty in -1..1 (clamped; NaN counts as 0). Out-of-range index: ignored. */
void pcr_plant_set_duty(pcr_plant *plant, int index, double duty);
/** Set the external force on a rod (positive opposes extension). Out-of-range index: ignored. */
void pcr_plant_set_load(pcr_plant *plant, int index, double force_n);
/** Jam (nonzero) or free (0) an actuator at run time (fault injection). */
void pcr_plant_set_stuck(pcr_plant *plant, int index, int stuck);
/** Opens (nonzero) or reconnects the wiper wire of actuator `index`'s pot: open, it reads 0 V. */
void pcr_plant_set_pot_open(pcr_plant *plant, int index, int open);
/** Change an actuator's speed scale at run time (fault injection), clamped to 0..1. */
void pcr_plant_set_speed_scale(pcr_plant *plant, int index, double scale);

/** Set every actuator's duty from the motor it is wired to on the shield bus. */
void pcr_plant_drive_from_shields(pcr_plant *plant, const pcr_shield_bus *bus);

/**
 * The firmware drives Arduino pin `pin` to `high` at time `now_s` (its own clock, s): the
 * PD_SCK of a load cell clocks its HX711 model, which reads the rod's load then. Other
 * pins: ignored.
 */
void pcr_plant_gpio_write(pcr_plant *plant, int pin, int high, double now_s);
/** The level (1 high, 0 low) of Arduino pin `pin` at `now_s`: a load cell's DOUT; 1 (a
 *  pull-up) on any other pin. */
int pcr_plant_gpio_read(pcr_plant *plant, int pin, double now_s);

/** Silences (nonzero: its DOUT stays high, no result is ever ready, as with a chip that lost
 *  its supply) or revives the load cell of actuator `index` (a force the model cannot give). */
void pcr_plant_set_cell_silent(pcr_plant *plant, int index, int silent);

/** Advance the plant by one fixed step of params.step_s. */
void pcr_plant_step(pcr_plant *plant);
/** Simulated time since init, in seconds (steps * step_s). */
double pcr_plant_time_s(const pcr_plant *plant);

/** True rod position in metres (0 for an out-of-range index). */
double pcr_plant_position_m(const pcr_plant *plant, int index);
/** Potentiometer wiper voltage in millivolts; draws fresh noise on every call. */
double pcr_plant_pot_mv(pcr_plant *plant, int index);
/** A 10-bit conversion of the wiper voltage (0..1023), as analogRead returns it. */
int pcr_plant_adc_counts(pcr_plant *plant, int index);
/** Jaw angle in radians relative to its initial angle (0 for an out-of-range index). */
double pcr_plant_jaw_angle_rad(const pcr_plant *plant, int jaw);

/**
 * Set one parameter by its key, e.g. "step_s", "seed", "actuator.3.stroke_m",
 * "jaw.1.pulley_diameter_m".  Keys are the field names above.  Does not
 * validate the whole set: call pcr_plant_validate afterwards.
 */
int pcr_plant_set_param(pcr_plant_params *params, const char *key, double value);
/**
 * Apply one "key = value" line; blank lines and lines starting with '#' are
 * accepted and ignored.
 */
int pcr_plant_parse_line(pcr_plant_params *params, const char *line);
/** Read a whole parameter file of "key = value" lines, then validate it. */
int pcr_plant_load_file(pcr_plant_params *params, const char *path);
/** Write every parameter in use as "key = value" lines (the format load_file reads). */
int pcr_plant_write(const pcr_plant_params *params, FILE *out);
/** pcr_plant_write to a file at path. */
int pcr_plant_save_file(const pcr_plant_params *params, const char *path);

#ifdef __cplusplus
}
#endif

#endif /* PCR_PLANT_H */
