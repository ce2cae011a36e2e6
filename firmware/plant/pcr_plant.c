/*
 * pcr_plant.c - the simulated actuator plant (see pcr_plant.h).
 */
#include "pcr_plant.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

size_t pcr_plant_params_size(void) { return sizeof(pcr_plant_params); }

size_t pcr_plant_size(void) { return sizeof(pcr_plant); }

/* ---- validation ------------------------------------------------------ */

static int finite_at_least(double v, double min) { return isfinite(v) && v >= min; }

static int finite_positive(double v) { return isfinite(v) && v > 0.0; }

#define ARDUINO_PINS 70

static int pin_valid(int32_t pin) { return pin >= 0 && pin < ARDUINO_PINS; }

/* No cell, or one on two distinct pins with a usable calibration. */
static int cell_valid(const pcr_actuator_params *a) {
    if (a->cell_fitted == 0) return 1;
    return a->cell_fitted == 1 && pin_valid(a->cell_dout_pin) && pin_valid(a->cell_sck_pin) && a->cell_dout_pin != a->cell_sck_pin &&
           isfinite(a->cell_counts_per_n) && a->cell_counts_per_n != 0.0 && isfinite(a->cell_offset_counts);
}

static int has_cells(const pcr_plant_params *p) {
    for (int i = 0; i < p->actuator_count; ++i) {
        if (p->actuator[i].cell_fitted) return 1;
    }
    return 0;
}

static int actuator_valid(const pcr_actuator_params *a) {
    return finite_positive(a->stroke_m) && finite_positive(a->no_load_speed_m_s) &&
           finite_positive(a->stall_force_n) && finite_at_least(a->start_duty, 0.0) &&
           a->start_duty < 1.0 && finite_at_least(a->time_constant_s, 0.0) &&
           finite_at_least(a->backlash_m, 0.0) && a->backlash_m < a->stroke_m &&
           isfinite(a->pot_low_mv) && isfinite(a->pot_high_mv) &&
           a->pot_low_mv != a->pot_high_mv && finite_at_least(a->pot_linearity, 0.0) &&
           a->pot_linearity < 0.5 && finite_at_least(a->pot_noise_mv, 0.0) &&
           finite_at_least(a->initial_position_m, 0.0) &&
           a->initial_position_m <= a->stroke_m && finite_at_least(a->speed_scale, 0.0) &&
           a->speed_scale <= 1.0 && a->shield >= 0 && a->shield < PCR_SHIELD_MAX &&
           a->motor >= 1 && a->motor <= PCR_SHIELD_MOTORS && (a->pot_open == 0 || a->pot_open == 1) &&
           (a->motor_reversed == 0 || a->motor_reversed == 1) &&
           isfinite(a->initial_load_n) && cell_valid(a);
}

static int leg_valid(int leg, int count) { return leg == -1 || (leg >= 0 && leg < count); }

static int jaw_valid(const pcr_jaw_params *j, int count) {
    return j->cable_a >= 0 && j->cable_a < count && j->cable_b >= 0 && j->cable_b < count &&
           j->cable_a != j->cable_b && leg_valid(j->leg_a, count) &&
           leg_valid(j->leg_b, count) && finite_positive(j->pulley_diameter_m);
}

int pcr_plant_validate(const pcr_plant_params *p) {
    if (p->actuator_count < 1 || p->actuator_count > PCR_PLANT_MAX_ACTUATORS ||
        p->jaw_count < 0 || p->jaw_count > PCR_PLANT_MAX_JAWS) {
        return PCR_PLANT_BAD_COUNT;
    }
    if (!finite_positive(p->step_s) || !finite_positive(p->adc_reference_mv)) {
        return PCR_PLANT_BAD_GLOBAL;
    }
    for (int i = 0; i < p->actuator_count; ++i) {
        if (!actuator_valid(&p->actuator[i])) return PCR_PLANT_BAD_ACTUATOR;
    }
    for (int j = 0; j < p->jaw_count; ++j) {
        if (!jaw_valid(&p->jaw[j], p->actuator_count)) return PCR_PLANT_BAD_JAW;
    }
    if (has_cells(p) && !finite_positive(p->cell_rate_sps)) return PCR_PLANT_BAD_GLOBAL;
    return PCR_PLANT_OK;
}

/* ---- noise ----------------------------------------------------------- */

/* splitmix64: small, well mixed, and any seed (including 0) works. */
static uint64_t next_u64(uint64_t *state) {
    uint64_t z = (*state += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

/* Uniform in (0, 1]: never 0, so log() below is finite. */
static double next_unit(uint64_t *state) {
    return ((double)(next_u64(state) >> 11) + 1.0) * (1.0 / 9007199254740992.0);
}

/* Standard normal sample (Box-Muller, one of the pair). */
static double next_gaussian(uint64_t *state) {
    double u1 = next_unit(state);
    double u2 = next_unit(state);
    return sqrt(-2.0 * log(u1)) * cos(2.0 * M_PI * u2);
}

/* ---- life cycle ------------------------------------------------------ */

static int index_ok(const pcr_plant *plant, int index) {
    return index >= 0 && index < plant->params.actuator_count;
}

/* Position of a cable relative to the tube it runs through. */
static double cable_relative_m(const pcr_plant *plant, int cable, int leg) {
    double leg_m = leg >= 0 ? plant->actuator[leg].rod_m : 0.0;
    return plant->actuator[cable].rod_m - leg_m;
}

static double jaw_differential_m(const pcr_plant *plant, int jaw) {
    const pcr_jaw_params *j = &plant->params.jaw[jaw];
    return cable_relative_m(plant, j->cable_a, j->leg_a) -
           cable_relative_m(plant, j->cable_b, j->leg_b);
}

int pcr_plant_init(pcr_plant *plant, const pcr_plant_params *params) {
    int rc = pcr_plant_validate(params);
    if (rc != PCR_PLANT_OK) return rc;
    memset(plant, 0, sizeof(*plant));
    plant->params = *params;
    plant->rng = params->seed;
    for (int i = 0; i < params->actuator_count; ++i) {
        plant->actuator[i].nut_m = params->actuator[i].initial_position_m;
        plant->actuator[i].rod_m = params->actuator[i].initial_position_m;
        plant->actuator[i].load_n = params->actuator[i].initial_load_n;
        const pcr_actuator_params *a = &params->actuator[i];
        pcr_hx711_params cell = {a->cell_dout_pin, a->cell_sck_pin, a->cell_counts_per_n, a->cell_offset_counts,
                                 params->cell_rate_sps};
        if (a->cell_fitted) pcr_hx711_init(&plant->cell[i], &cell, 0.0);
    }
    for (int j = 0; j < params->jaw_count; ++j) {
        plant->jaw_reference_m[j] = jaw_differential_m(plant, j);
    }
    return PCR_PLANT_OK;
}

pcr_plant *pcr_plant_create(const pcr_plant_params *params, int *rc) {
    pcr_plant *plant = malloc(sizeof(*plant));
    if (plant == NULL) {
        *rc = PCR_PLANT_IO;
        return NULL;
    }
    *rc = pcr_plant_init(plant, params);
    if (*rc != PCR_PLANT_OK) {
        free(plant);
        return NULL;
    }
    return plant;
}

void pcr_plant_destroy(pcr_plant *plant) { free(plant); }

/* ---- inputs ---------------------------------------------------------- */

static double clamp(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

void pcr_plant_set_duty(pcr_plant *plant, int index, double duty) {
    if (!index_ok(plant, index)) return;
    plant->actuator[index].duty = isnan(duty) ? 0.0 : clamp(duty, -1.0, 1.0);
}

void pcr_plant_set_load(pcr_plant *plant, int index, double force_n) {
    if (!index_ok(plant, index)) return;
    plant->actuator[index].load_n = isfinite(force_n) ? force_n : 0.0;
}

void pcr_plant_set_stuck(pcr_plant *plant, int index, int stuck) {
    if (!index_ok(plant, index)) return;
    plant->params.actuator[index].stuck = stuck != 0;
    if (stuck) plant->actuator[index].speed_m_s = 0.0;
}

void pcr_plant_set_pot_open(pcr_plant *plant, int index, int open) {
    if (!index_ok(plant, index)) return;
    plant->params.actuator[index].pot_open = open != 0;
}

void pcr_plant_set_speed_scale(pcr_plant *plant, int index, double scale) {
    if (!index_ok(plant, index)) return;
    plant->params.actuator[index].speed_scale = isnan(scale) ? 0.0 : clamp(scale, 0.0, 1.0);
}

void pcr_plant_drive_from_shields(pcr_plant *plant, const pcr_shield_bus *bus) {
    for (int i = 0; i < plant->params.actuator_count; ++i) {
        const pcr_actuator_params *p = &plant->params.actuator[i];
        double duty = pcr_shield_motor_duty(bus, p->shield, p->motor);
        pcr_plant_set_duty(plant, i, p->motor_reversed ? -duty : duty);
    }
}

/* ---- dynamics -------------------------------------------------------- */

/*
 * Speed the nut settles to for the commanded duty: linear torque-speed
 * curve of a DC motor behind a self-locking lead screw.  Below the start
 * duty static friction wins; the load can slow and stall the motor but
 * never back-drive the screw.
 */
static double target_speed_m_s(const pcr_actuator_params *p, const pcr_actuator_state *s) {
    double magnitude = fabs(s->duty);
    if (p->stuck || magnitude <= p->start_duty) return 0.0;
    double direction = s->duty > 0.0 ? 1.0 : -1.0;
    double effective = (magnitude - p->start_duty) / (1.0 - p->start_duty);
    double opposing = direction * s->load_n / p->stall_force_n;
    double drive = effective - opposing;
    if (drive <= 0.0) return 0.0;
    return direction * p->no_load_speed_m_s * p->speed_scale * fmin(drive, 1.0);
}

/* Backlash as a play operator: the rod follows the nut once the gap closes. */
static double rod_after_play(double rod, double nut, double half_play) {
    if (nut - rod > half_play) return nut - half_play;
    if (rod - nut > half_play) return nut + half_play;
    return rod;
}

/* Below this a decaying speed is taken as rest (static friction holds the nut). */
#define REST_SPEED_M_S 1e-6

static void step_actuator(const pcr_actuator_params *p, pcr_actuator_state *s, double dt) {
    double target = target_speed_m_s(p, s);
    if (p->stuck || (target == 0.0 && fabs(s->speed_m_s) < REST_SPEED_M_S)) {
        s->speed_m_s = 0.0;
    } else if (p->time_constant_s > 0.0) {
        s->speed_m_s += (target - s->speed_m_s) * (1.0 - exp(-dt / p->time_constant_s));
    } else {
        s->speed_m_s = target;
    }
    double half_play = 0.5 * p->backlash_m;
    double nut = s->nut_m + s->speed_m_s * dt;
    double nut_limited = clamp(nut, -half_play, p->stroke_m + half_play);
    if (nut_limited != nut) s->speed_m_s = 0.0;
    s->nut_m = nut_limited;
    s->rod_m = clamp(rod_after_play(s->rod_m, s->nut_m, half_play), 0.0, p->stroke_m);
}

void pcr_plant_step(pcr_plant *plant) {
    for (int i = 0; i < plant->params.actuator_count; ++i) {
        step_actuator(&plant->params.actuator[i], &plant->actuator[i], plant->params.step_s);
    }
    plant->steps += 1;
}

double pcr_plant_time_s(const pcr_plant *plant) {
    return (double)plant->steps * plant->params.step_s;
}

/* ---- outputs --------------------------------------------------------- */

double pcr_plant_position_m(const pcr_plant *plant, int index) {
    return index_ok(plant, index) ? plant->actuator[index].rod_m : 0.0;
}

double pcr_plant_pot_mv(pcr_plant *plant, int index) {
    if (!index_ok(plant, index)) return 0.0;
    const pcr_actuator_params *p = &plant->params.actuator[index];
    if (p->pot_open) return 0.0;
    double fraction = plant->actuator[index].rod_m / p->stroke_m;
    double span = p->pot_high_mv - p->pot_low_mv;
    double nonlinear = p->pot_linearity * span * sin(M_PI * fraction);
    double noise = p->pot_noise_mv > 0.0 ? p->pot_noise_mv * next_gaussian(&plant->rng) : 0.0;
    double mv = p->pot_low_mv + span * fraction + nonlinear + noise;
    return clamp(mv, 0.0, plant->params.adc_reference_mv);
}

int pcr_plant_adc_counts(pcr_plant *plant, int index) {
    double mv = pcr_plant_pot_mv(plant, index);
    double counts = floor(mv * 1024.0 / plant->params.adc_reference_mv);
    return (int)clamp(counts, 0.0, 1023.0);
}

/* The cable's two ends move in opposite directions by (D/2) * angle each (the arc
 * they wind on or off the capstan), so the differential of the two ends is D * angle. */
double pcr_plant_jaw_angle_rad(const pcr_plant *plant, int jaw) {
    if (jaw < 0 || jaw >= plant->params.jaw_count) return 0.0;
    double diameter = plant->params.jaw[jaw].pulley_diameter_m;
    return (jaw_differential_m(plant, jaw) - plant->jaw_reference_m[jaw]) / diameter;
}

/* ---- load cells ------------------------------------------------------ */

/* The actuator whose load cell has `pin` as DOUT (sck = 0) or PD_SCK (sck = 1), or -1. */
static int cell_on(const pcr_plant *plant, int pin, int sck) {
    for (int i = 0; i < plant->params.actuator_count; ++i) {
        const pcr_actuator_params *a = &plant->params.actuator[i];
        if (a->cell_fitted && (sck ? a->cell_sck_pin : a->cell_dout_pin) == pin) return i;
    }
    return -1;
}

void pcr_plant_gpio_write(pcr_plant *plant, int pin, int high, double now_s) {
    int i = cell_on(plant, pin, 1);
    if (i >= 0) pcr_hx711_sck(&plant->cell[i], high, now_s, plant->actuator[i].load_n);
}

int pcr_plant_gpio_read(pcr_plant *plant, int pin, double now_s) {
    int i = cell_on(plant, pin, 0);
    if (i < 0 || plant->cell_silent[i]) return 1;
    return pcr_hx711_dout(&plant->cell[i], now_s, plant->actuator[i].load_n);
}

void pcr_plant_set_cell_silent(pcr_plant *plant, int index, int silent) {
    if (!index_ok(plant, index)) return;
    plant->cell_silent[index] = silent != 0;
}

/* ---- parameters by key ----------------------------------------------- */

typedef enum { FIELD_F64, FIELD_I32, FIELD_U64 } field_kind;

typedef struct {
    const char *name;
    field_kind kind;
    size_t offset;
} field;

#define F(type, member, kind) {#member, kind, offsetof(type, member)}

static const field global_fields[] = {
    F(pcr_plant_params, actuator_count, FIELD_I32),
    F(pcr_plant_params, jaw_count, FIELD_I32),
    F(pcr_plant_params, step_s, FIELD_F64),
    F(pcr_plant_params, adc_reference_mv, FIELD_F64),
    F(pcr_plant_params, seed, FIELD_U64),
    F(pcr_plant_params, cell_rate_sps, FIELD_F64),
};

static const field actuator_fields[] = {
    F(pcr_actuator_params, stroke_m, FIELD_F64),
    F(pcr_actuator_params, no_load_speed_m_s, FIELD_F64),
    F(pcr_actuator_params, stall_force_n, FIELD_F64),
    F(pcr_actuator_params, start_duty, FIELD_F64),
    F(pcr_actuator_params, time_constant_s, FIELD_F64),
    F(pcr_actuator_params, backlash_m, FIELD_F64),
    F(pcr_actuator_params, pot_low_mv, FIELD_F64),
    F(pcr_actuator_params, pot_high_mv, FIELD_F64),
    F(pcr_actuator_params, pot_linearity, FIELD_F64),
    F(pcr_actuator_params, pot_noise_mv, FIELD_F64),
    F(pcr_actuator_params, initial_position_m, FIELD_F64),
    F(pcr_actuator_params, speed_scale, FIELD_F64),
    F(pcr_actuator_params, stuck, FIELD_I32),
    F(pcr_actuator_params, shield, FIELD_I32),
    F(pcr_actuator_params, motor, FIELD_I32),
    F(pcr_actuator_params, motor_reversed, FIELD_I32),
    F(pcr_actuator_params, cell_fitted, FIELD_I32),
    F(pcr_actuator_params, cell_dout_pin, FIELD_I32),
    F(pcr_actuator_params, cell_sck_pin, FIELD_I32),
    F(pcr_actuator_params, cell_counts_per_n, FIELD_F64),
    F(pcr_actuator_params, cell_offset_counts, FIELD_F64),
    F(pcr_actuator_params, initial_load_n, FIELD_F64),
};

static const field jaw_fields[] = {
    F(pcr_jaw_params, cable_a, FIELD_I32),
    F(pcr_jaw_params, cable_b, FIELD_I32),
    F(pcr_jaw_params, leg_a, FIELD_I32),
    F(pcr_jaw_params, leg_b, FIELD_I32),
    F(pcr_jaw_params, pulley_diameter_m, FIELD_F64),
};

#undef F

#define COUNT(a) (sizeof(a) / sizeof((a)[0]))

static int store(void *base, const field *f, double value) {
    char *at = (char *)base + f->offset;
    if (f->kind == FIELD_F64) {
        *(double *)at = value;
        return PCR_PLANT_OK;
    }
    if (!isfinite(value) || value != floor(value)) return PCR_PLANT_BAD_VALUE;
    if (f->kind == FIELD_I32) {
        if (value < -2147483648.0 || value > 2147483647.0) return PCR_PLANT_BAD_VALUE;
        *(int32_t *)at = (int32_t)value;
    } else {
        if (value < 0.0 || value >= 18446744073709551616.0) return PCR_PLANT_BAD_VALUE;
        *(uint64_t *)at = (uint64_t)value;
    }
    return PCR_PLANT_OK;
}

static int store_named(void *base, const field *fields, size_t n, const char *name,
                       double value) {
    for (size_t i = 0; i < n; ++i) {
        if (strcmp(fields[i].name, name) == 0) return store(base, &fields[i], value);
    }
    return PCR_PLANT_BAD_KEY;
}

/* Parse "<index>.<name>" after a prefix; returns the name or NULL. */
static const char *indexed(const char *rest, int limit, int *index) {
    char *end = NULL;
    long i = strtol(rest, &end, 10);
    if (end == rest || *end != '.' || i < 0 || i >= limit) return NULL;
    *index = (int)i;
    return end + 1;
}

int pcr_plant_set_param(pcr_plant_params *params, const char *key, double value) {
    int index = 0;
    const char *name = NULL;
    if (strncmp(key, "actuator.", 9) == 0) {
        name = indexed(key + 9, PCR_PLANT_MAX_ACTUATORS, &index);
        if (name == NULL) return PCR_PLANT_BAD_KEY;
        return store_named(&params->actuator[index], actuator_fields, COUNT(actuator_fields),
                           name, value);
    }
    if (strncmp(key, "jaw.", 4) == 0) {
        name = indexed(key + 4, PCR_PLANT_MAX_JAWS, &index);
        if (name == NULL) return PCR_PLANT_BAD_KEY;
        return store_named(&params->jaw[index], jaw_fields, COUNT(jaw_fields), name, value);
    }
    return store_named(params, global_fields, COUNT(global_fields), key, value);
}

static char *trim(char *s) {
    while (isspace((unsigned char)*s)) ++s;
    char *end = s + strlen(s);
    while (end > s && isspace((unsigned char)end[-1])) --end;
    *end = '\0';
    return s;
}

/* Integers beyond 2^53 (seeds) must not pass through a double. */
static int set_seed(pcr_plant_params *params, const char *text) {
    char *end = NULL;
    errno = 0;
    unsigned long long v = strtoull(text, &end, 10);
    if (errno != 0 || *end != '\0' || text[0] == '-') return PCR_PLANT_BAD_VALUE;
    params->seed = (uint64_t)v;
    return PCR_PLANT_OK;
}

int pcr_plant_parse_line(pcr_plant_params *params, const char *line) {
    char buffer[256];
    size_t len = strlen(line);
    if (len >= sizeof(buffer)) return PCR_PLANT_BAD_VALUE;
    memcpy(buffer, line, len + 1);
    char *text = trim(buffer);
    if (*text == '\0' || *text == '#') return PCR_PLANT_OK;
    char *eq = strchr(text, '=');
    if (eq == NULL) return PCR_PLANT_BAD_VALUE;
    *eq = '\0';
    char *key = trim(text);
    char *value = trim(eq + 1);
    if (strcmp(key, "seed") == 0) return set_seed(params, value);
    char *end = NULL;
    double v = strtod(value, &end);
    if (end == value || *end != '\0') return PCR_PLANT_BAD_VALUE;
    return pcr_plant_set_param(params, key, v);
}

int pcr_plant_load_file(pcr_plant_params *params, const char *path) {
    FILE *in = fopen(path, "r");
    if (in == NULL) return PCR_PLANT_IO;
    char line[256];
    int rc = PCR_PLANT_OK;
    while (rc == PCR_PLANT_OK && fgets(line, sizeof(line), in) != NULL) {
        rc = pcr_plant_parse_line(params, line);
    }
    fclose(in);
    return rc == PCR_PLANT_OK ? pcr_plant_validate(params) : rc;
}

static int write_fields(FILE *out, const char *prefix, const void *base, const field *fields,
                        size_t n) {
    for (size_t i = 0; i < n; ++i) {
        const char *at = (const char *)base + fields[i].offset;
        int w = 0;
        if (fields[i].kind == FIELD_F64) {
            w = fprintf(out, "%s%s = %.17g\n", prefix, fields[i].name, *(const double *)at);
        } else if (fields[i].kind == FIELD_I32) {
            w = fprintf(out, "%s%s = %d\n", prefix, fields[i].name, (int)*(const int32_t *)at);
        } else {
            w = fprintf(out, "%s%s = %llu\n", prefix, fields[i].name,
                        (unsigned long long)*(const uint64_t *)at);
        }
        if (w < 0) return PCR_PLANT_IO;
    }
    return PCR_PLANT_OK;
}

int pcr_plant_write(const pcr_plant_params *params, FILE *out) {
    char prefix[32];
    int rc = write_fields(out, "", params, global_fields, COUNT(global_fields));
    for (int i = 0; rc == PCR_PLANT_OK && i < params->actuator_count; ++i) {
        snprintf(prefix, sizeof(prefix), "actuator.%d.", i);
        rc = write_fields(out, prefix, &params->actuator[i], actuator_fields,
                          COUNT(actuator_fields));
    }
    for (int j = 0; rc == PCR_PLANT_OK && j < params->jaw_count; ++j) {
        snprintf(prefix, sizeof(prefix), "jaw.%d.", j);
        rc = write_fields(out, prefix, &params->jaw[j], jaw_fields, COUNT(jaw_fields));
    }
    return rc;
}

int pcr_plant_save_file(const pcr_plant_params *params, const char *path) {
    FILE *out = fopen(path, "w");
    if (out == NULL) return PCR_PLANT_IO;
    int rc = pcr_plant_write(params, out);
    if (fclose(out) != 0) rc = PCR_PLANT_IO;
    return rc;
}
