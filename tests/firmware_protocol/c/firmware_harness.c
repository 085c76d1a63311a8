/* A stand-alone driver of colony_firmware.c for the sanitizer and timing tests.
 *
 * It runs one robot over each wire with a test HAL and feeds it, from a seeded generator, valid
 * commands (speeds over the whole i16 range), releases (current and stale), emergency stops with
 * any payload, damaged and random CAN frames, serial bytes in random chunks with garbage, health
 * changes and clock jumps, checking after every step what must always hold: no wheel turns unless
 * RUNNING, no wheel beyond the speed limit, no change faster than the ramp except a brake to zero,
 * every fresh valid command is answered by exactly one report of its seq and a stale one by none,
 * every frame sent decodes. Built with -fsanitize=address,undefined it also proves the code free of
 * out-of-bounds access and undefined behaviour on those inputs. Then it times the handling of
 * commands (colony_fw_on_can / colony_fw_on_serial until the replies are handed to the HAL) and
 * prints the minimum over batches, in nanoseconds per command.
 *
 * Serial runs twice: bytes straight to colony_fw_on_serial, then through colony_fw_serial_isr first.
 * Before the runs, checks that need a HAL of their own: a stop landing during set_wheels, a send
 * that overruns the poll budget, a stuck random16, optional HAL functions left NULL.
 *
 * Usage: firmware_harness STEPS SEED; prints "steps N failures F", then "ns_per_command WIRE X".
 * firmware_harness 0 0 overflow (or signed) plants a bug on purpose: a sanitized build must abort.
 */

#define _POSIX_C_SOURCE 199309L

#include "colony_firmware.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static unsigned long failures = 0;
#define CHECK(condition, what) do { if (!(condition)) { ++failures; if (failures < 20) printf("FAIL %s\n", what); } } while (0)

typedef struct {
    uint32_t now;
    uint16_t ranges[COLONY_FW_RANGE_COUNT];
    int32_t travel[2];
    uint8_t health;
    uint8_t status;
    int16_t wheels[2];
    uint32_t wheels_set_ms;
    uint32_t kicks;
    uint32_t random;
    unsigned reports;
    uint16_t last_report_seq;
    unsigned sent;
} test_hal_t;

static uint32_t rng_state = 1u;
static uint32_t next_random(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 17;
    rng_state ^= rng_state << 5;
    return rng_state;
}

static test_hal_t *hal_of(void *context) { return (test_hal_t *)context; }
static uint32_t now_ms(void *context) { return hal_of(context)->now; }
static void read_ranges(void *context, uint16_t codes[COLONY_FW_RANGE_COUNT])
{
    memcpy(codes, hal_of(context)->ranges, sizeof hal_of(context)->ranges);
}
static uint8_t read_sensor_status(void *context) { return hal_of(context)->status; }
#define MAX_SPEED 300
#define RAMP 20

static long magnitude(long x) { return x < 0 ? -x : x; }

static void set_wheels(void *context, int16_t left, int16_t right)
{
    test_hal_t *hal = hal_of(context);
    long allowed = (long)RAMP * (long)(hal->now - hal->wheels_set_ms);
    CHECK(magnitude(left) <= MAX_SPEED && magnitude(right) <= MAX_SPEED, "no wheel beyond the speed limit");
    CHECK((left == 0 && right == 0) ||
          (magnitude((long)left - hal->wheels[0]) <= allowed && magnitude((long)right - hal->wheels[1]) <= allowed),
          "no wheel changes faster than the ramp, but to brake");
    hal->wheels[0] = left;
    hal->wheels[1] = right;
    hal->wheels_set_ms = hal->now;
}
static void read_odometry(void *context, int32_t travel[2])
{
    travel[0] = hal_of(context)->travel[0];
    travel[1] = hal_of(context)->travel[1];
}
static uint8_t read_health(void *context) { return hal_of(context)->health; }
static uint16_t random16(void *context) { (void)context; return (uint16_t)next_random(); }
static uint32_t unique_id(void *context) { (void)context; return 0xC0105EEDu; }
static void kick_watchdog(void *context) { ++hal_of(context)->kicks; }

static void note_payload(test_hal_t *hal, unsigned kind, const uint8_t *payload, size_t length)
{
    ++hal->sent;
    if (kind == COLONY_KIND_SENSOR_REPORT) {
        colony_sensor_report_t report;
        CHECK(colony_sensor_report_unpack(&report, payload, length) == COLONY_OK, "report decodes");
        ++hal->reports;
        hal->last_report_seq = report.seq;
    } else if (kind == COLONY_KIND_SENSOR_HIGH) {
        colony_sensor_high_t high;
        CHECK(colony_sensor_high_unpack(&high, payload, length) == COLONY_OK, "high half decodes");
        ++hal->reports;
        hal->last_report_seq = high.seq;
    } else if (kind == COLONY_KIND_SENSOR_LOW) {
        colony_sensor_low_t low;
        CHECK(colony_sensor_low_unpack(&low, payload, length) == COLONY_OK, "low half decodes");
    } else if (kind == COLONY_KIND_HEARTBEAT) {
        colony_heartbeat_t beat;
        CHECK(colony_heartbeat_unpack(&beat, payload, length) == COLONY_OK, "heartbeat decodes");
    } else if (kind == COLONY_KIND_STATUS) {
        colony_status_t status;
        CHECK(colony_status_unpack(&status, payload, length) == COLONY_OK, "status decodes");
    } else if (kind == COLONY_KIND_IDENTITY) {
        colony_identity_t identity;
        CHECK(colony_identity_unpack(&identity, payload, length) == COLONY_OK && identity.unique_id == 0xC0105EEDu,
              "identity decodes");
    } else if (kind == COLONY_KIND_RECEIVE_COUNTERS) {
        colony_receive_counters_t counters;
        CHECK(colony_receive_counters_unpack(&counters, payload, length) == COLONY_OK, "receive counters decode");
    } else if (kind == COLONY_KIND_SAFETY_COUNTERS) {
        colony_safety_counters_t counters;
        CHECK(colony_safety_counters_unpack(&counters, payload, length) == COLONY_OK, "safety counters decode");
    } else if (kind == COLONY_KIND_ODOMETRY) {
        colony_odometry_t odometry;
        CHECK(colony_odometry_unpack(&odometry, payload, length) == COLONY_OK, "odometry decodes");
    } else {
        CHECK(0, "a robot sends only robot-to-host kinds");
    }
}

static int send_can(void *context, uint16_t id, const uint8_t *data, uint8_t length, int fd)
{
    unsigned kind = (unsigned)id >> COLONY_ROBOT_ID_BITS;
    CHECK((id & COLONY_MAX_ROBOT_ID) == 3u, "frames carry the robot's id");
    CHECK(fd == (kind == COLONY_KIND_SENSOR_REPORT), "only the whole report is an FD frame");
    CHECK(length <= (fd ? 64u : 8u), "classic frames carry at most 8 bytes");
    note_payload(hal_of(context), kind, data, length);
    return 0;
}

static int send_serial(void *context, const uint8_t *bytes, size_t length)
{
    colony_frame_t frame;
    CHECK(length >= 2u && bytes[length - 1u] == 0u, "a serial frame ends in its delimiter");
    CHECK(colony_frame_decode(&frame, bytes, length - 1u) == COLONY_OK, "serial frame decodes");
    CHECK(frame.robot_id == 3u, "serial frames carry the robot's id");
    note_payload(hal_of(context), frame.kind, frame.payload, frame.length);
    return 0;
}

/* The test HAL over `state`, zeroed. */
static colony_hal_t test_hal(test_hal_t *state)
{
    colony_hal_t hal;
    memset(state, 0, sizeof *state);
    hal.context = state;
    hal.now_ms = now_ms;
    hal.read_ranges = read_ranges;
    hal.read_sensor_status = read_sensor_status;
    hal.set_wheels = set_wheels;
    hal.read_odometry = read_odometry;
    hal.read_health = read_health;
    hal.random16 = random16;
    hal.unique_id = unique_id;
    hal.kick_watchdog = kick_watchdog;
    hal.read_stop_input = NULL;
    hal.send_can = send_can;
    hal.send_serial = send_serial;
    return hal;
}

static void random_inputs(test_hal_t *hal)
{
    unsigned i;
    for (i = 0u; i < COLONY_FW_RANGE_COUNT; ++i) {
        hal->ranges[i] = (uint16_t)(next_random() % 4200u); /* beyond 4095 too: the firmware must refuse those */
    }
    hal->travel[0] += (int32_t)(next_random() % 41u) - 20;
    hal->travel[1] += (int32_t)(next_random() % 41u) - 20;
    hal->status = (uint8_t)next_random();
}

static void command_payload(uint8_t *payload, uint16_t seq, uint8_t flags)
{
    colony_command_t command;
    uint32_t wide = next_random() % 4u == 0u;
    command.left_speed_mm_s = (int16_t)(wide ? (int32_t)(next_random() & 0xFFFFu) - 32768 : (int32_t)(next_random() % 701u) - 350);
    command.right_speed_mm_s = (int16_t)(wide ? (int32_t)(next_random() & 0xFFFFu) - 32768 : (int32_t)(next_random() % 701u) - 350);
    command.seq = seq;
    command.flags = flags;
    (void)colony_command_pack(payload, COLONY_COMMAND_LENGTH, 3u, &command);
}

static void check_invariants(const colony_firmware_t *fw, const test_hal_t *hal)
{
    if (fw->state != COLONY_ROBOT_STATE_RUNNING) {
        CHECK(hal->wheels[0] == 0 && hal->wheels[1] == 0, "no wheel turns unless RUNNING");
    }
    CHECK(colony_fw_latched(fw) == (fw->latch_reason != COLONY_LATCH_NONE), "a latch has a reason, a release none");
    if (hal->health & COLONY_HEALTH_FLAGS_MOTOR_FAULT) {
        CHECK(fw->state == COLONY_ROBOT_STATE_FAULT, "a motor fault means FAULT");
    }
    CHECK(fw->state <= COLONY_ROBOT_STATE_FAULT, "a known state");
}

/* In the third serial run every chunk goes through the receive interrupt's stop detector first, as
 * the example HAL's UART interrupt does (the main loop then leaves stop frames to it). */
static int serial_isr = 0;

static void serial_bytes(colony_firmware_t *fw, const uint8_t *bytes, size_t length)
{
    if (serial_isr) {
        colony_fw_serial_isr(fw, bytes, length);
    }
    colony_fw_on_serial(fw, bytes, length);
}

static void deliver(colony_firmware_t *fw, colony_wire_t wire, uint16_t id, const uint8_t *payload, size_t length,
                    uint16_t frame_seq)
{
    if (wire == COLONY_WIRE_SERIAL) {
        uint8_t frame[COLONY_MAX_FRAME + 1u];
        int n = colony_frame_encode(frame, sizeof frame, (unsigned)id >> COLONY_ROBOT_ID_BITS, id & COLONY_MAX_ROBOT_ID,
                                    frame_seq, payload, length);
        size_t at = 0u;
        CHECK(n > 0, "host frame encodes");
        while (n > 0 && at < (size_t)n) { /* in random chunks */
            size_t chunk = 1u + next_random() % 9u;
            if (chunk > (size_t)n - at) {
                chunk = (size_t)n - at;
            }
            serial_bytes(fw, frame + at, chunk);
            at += chunk;
        }
    } else {
        colony_fw_on_can(fw, id, payload, (uint8_t)length, 0);
    }
}

static void run(colony_wire_t wire, unsigned long steps)
{
    colony_firmware_t fw;
    colony_hal_t hal;
    colony_fw_config_t config;
    test_hal_t state;
    unsigned long step;
    uint16_t seq = 0u;
    hal = test_hal(&state);
    colony_fw_default_config(&config, 3u, wire);
    config.odometry_every = 2u;
    state.now = 0xFFFFF000u; /* the clock wraps during the run */
    CHECK(colony_fw_init(&fw, &hal, &config) == COLONY_OK, "init");
    colony_fw_boot(&fw);
    for (step = 0u; step < steps; ++step) {
        uint32_t roll = next_random() % 100u;
        uint8_t payload[COLONY_MAX_PAYLOAD + 8u];
        state.now += next_random() % 100u < 95u ? next_random() % 30u : 90u + next_random() % 200u;
        random_inputs(&state);
        if (roll < 55u) {
            unsigned before = state.reports;
            static const uint8_t flags[] = {0x01u, 0x01u, 0x01u, 0x01u, 0x02u, 0x00u, 0x03u, 0x01u};
            int stale = fw.has_seq && next_random() % 10u == 0u;
            uint16_t sent = stale ? (uint16_t)(seq - next_random() % 40u) : (uint16_t)(seq + 1u);
            uint32_t refused = fw.counters.stale_commands;
            if (!stale) {
                seq = sent;
            }
            command_payload(payload, sent, flags[next_random() % 8u]);
            deliver(&fw, wire, COLONY_CAN_ID(COLONY_KIND_COMMAND, 3u), payload, COLONY_COMMAND_LENGTH, seq);
            if (stale) {
                CHECK(state.reports == before && fw.counters.stale_commands == refused + 1u,
                      "a stale command is counted and answered by nothing");
            } else {
                CHECK(state.reports == before + 1u && state.last_report_seq == seq, "one report of the command's seq");
            }
        } else if (roll < 60u) {
            colony_release_t release;
            int current = next_random() % 4u != 0u;
            int was_latched = colony_fw_latched(&fw);
            uint16_t session = fw.session;
            release.boot_id = fw.boot_id;
            release.session = current ? fw.session : (uint16_t)(fw.session - 1u - next_random() % 3u);
            release.first_seq = (uint16_t)(seq + 1u);
            (void)colony_release_pack(payload, COLONY_RELEASE_LENGTH, 3u, &release);
            deliver(&fw, wire, COLONY_CAN_ID(COLONY_KIND_RELEASE, 3u), payload, COLONY_RELEASE_LENGTH, seq);
            CHECK(fw.session == session, "a release never moves the session");
            if (!current) {
                CHECK(colony_fw_latched(&fw) == was_latched, "an old session's release releases nothing");
            } else if (was_latched && !(state.health & COLONY_HEALTH_FLAGS_MOTOR_FAULT)) {
                CHECK(fw.state == COLONY_ROBOT_STATE_IDLE, "the current session's release releases");
            }
        } else if (roll < 65u) {
            uint16_t session = fw.session;
            int was_latched = colony_fw_latched(&fw);
            size_t length = next_random() % 4u == 0u ? next_random() % 9u : 1u;
            payload[0] = (uint8_t)next_random();
            if (wire == COLONY_WIRE_SERIAL) {
                length = 1u; /* the encoder writes only well-formed stops */
            }
            deliver(&fw, wire, 0u, payload, length, seq);
            CHECK(fw.state == COLONY_ROBOT_STATE_STOPPED || fw.state == COLONY_ROBOT_STATE_FAULT, "a stop latches");
            CHECK(fw.session == (uint16_t)(session + (was_latched ? 0u : 1u)), "a latch from released moves the session");
        } else if (roll < 75u) {
            unsigned before = state.reports;
            unsigned i;
            command_payload(payload, (uint16_t)(seq + 1u), 0x01u);
            payload[next_random() % COLONY_COMMAND_LENGTH] ^= (uint8_t)(1u << (next_random() % 8u));
            deliver(&fw, wire, COLONY_CAN_ID(COLONY_KIND_COMMAND, 3u), payload, COLONY_COMMAND_LENGTH, seq);
            CHECK(state.reports == before, "a damaged command is answered by nothing");
            for (i = 0u; i < sizeof payload; ++i) {
                payload[i] = (uint8_t)next_random();
            }
            if (wire == COLONY_WIRE_SERIAL) {
                static const uint8_t delimiter = 0u;
                uint8_t noise[2u * COLONY_MAX_FRAME + 2u]; /* longer than any frame, too */
                for (i = 0u; i < sizeof noise; ++i) {
                    noise[i] = (uint8_t)(1u + next_random() % 255u);
                }
                serial_bytes(&fw, noise, 1u + next_random() % sizeof noise);
                serial_bytes(&fw, &delimiter, 1u); /* line noise ends at a delimiter, as the mock's does */
            } else {
                colony_fw_on_can(&fw, (uint16_t)(next_random() % 0x800u), payload, (uint8_t)(next_random() % 70u),
                                 (int)(next_random() & 1u));
            }
        } else if (roll < 80u) {
            static const uint8_t health[] = {0u, 0u, 0u, COLONY_HEALTH_FLAGS_MOTOR_FAULT, COLONY_HEALTH_FLAGS_SENSOR_FAULT,
                                             COLONY_HEALTH_FLAGS_LOW_BATTERY, COLONY_HEALTH_FLAGS_BUS_ERROR, 0xFFu};
            state.health = health[next_random() % 8u];
        } else if (roll < 81u) {
            colony_fw_boot(&fw);
        }
        {
            uint32_t kicks = state.kicks;
            colony_fw_poll(&fw);
            CHECK(state.kicks == kicks + 1u, "a poll within budget kicks the hardware watchdog");
        }
        check_invariants(&fw, &state);
        CHECK(colony_fw_ms_until_event(&fw) <= 0xFFFFu, "the next event is within a timer's reach");
    }
}

/* --- checks that need a HAL of their own -------------------------------------------------- */

static colony_firmware_t *racing_fw = NULL;
static int race_armed = 0;
static int slow_send = 0;

/* An interrupt's stop lands while the HAL is applying a non-zero speed: the stop brakes first, then
 * the HAL's write of the old command completes. */
static void racing_set_wheels(void *context, int16_t left, int16_t right)
{
    if (race_armed && (left != 0 || right != 0)) {
        uint32_t since = hal_of(context)->wheels_set_ms;
        race_armed = 0;
        colony_fw_stop_from_isr(racing_fw);
        hal_of(context)->wheels_set_ms = since; /* the ramp check spans the whole call */
    }
    set_wheels(context, left, right);
}

static int slow_send_can(void *context, uint16_t id, const uint8_t *data, uint8_t length, int fd)
{
    if (slow_send) {
        hal_of(context)->now += 10u; /* the CAN controller's queue is stuck for 10 ms */
    }
    return send_can(context, id, data, length, fd);
}

static uint16_t stuck_random16(void *context) { (void)context; return 0x1234u; }

static void release_now(colony_firmware_t *fw, uint16_t first_seq)
{
    uint8_t payload[COLONY_RELEASE_LENGTH];
    colony_release_t release;
    release.boot_id = fw->boot_id;
    release.session = fw->session;
    release.first_seq = first_seq;
    (void)colony_release_pack(payload, sizeof payload, 3u, &release);
    colony_fw_on_can(fw, COLONY_CAN_ID(COLONY_KIND_RELEASE, 3u), payload, COLONY_RELEASE_LENGTH, 0);
}

static void command_now(colony_firmware_t *fw, uint16_t seq, int16_t speed)
{
    uint8_t payload[COLONY_COMMAND_LENGTH];
    colony_command_t command;
    command.left_speed_mm_s = speed;
    command.right_speed_mm_s = speed;
    command.seq = seq;
    command.flags = COLONY_COMMAND_FLAGS_ENABLE;
    (void)colony_command_pack(payload, sizeof payload, 3u, &command);
    colony_fw_on_can(fw, COLONY_CAN_ID(COLONY_KIND_COMMAND, 3u), payload, COLONY_COMMAND_LENGTH, 0);
}

static void unit_checks(void)
{
    colony_firmware_t fw;
    colony_hal_t hal;
    colony_fw_config_t config;
    test_hal_t state;
    uint32_t kicks;
    uint16_t boot_id;

    /* A stop an interrupt latches during the HAL's set_wheels call brakes again after it. */
    hal = test_hal(&state);
    hal.set_wheels = racing_set_wheels;
    colony_fw_default_config(&config, 3u, COLONY_WIRE_CAN);
    CHECK(colony_fw_init(&fw, &hal, &config) == COLONY_OK, "init");
    racing_fw = &fw;
    colony_fw_boot(&fw);
    release_now(&fw, 1u);
    state.now = 100u;
    race_armed = 1;
    command_now(&fw, 1u, 100);
    CHECK(race_armed == 0 && state.wheels[0] == 0 && state.wheels[1] == 0 && fw.speed_mm_s[0] == 0,
          "a stop latched during set_wheels brakes again after it");
    colony_fw_poll(&fw);
    CHECK(fw.state == COLONY_ROBOT_STATE_STOPPED && fw.latch_reason == COLONY_LATCH_EMERGENCY_STOP,
          "the interrupt's stop latches at the next poll");

    /* A poll whose heartbeat takes longer than the budget to send does not kick. */
    hal = test_hal(&state);
    hal.send_can = slow_send_can;
    CHECK(colony_fw_init(&fw, &hal, &config) == COLONY_OK, "init");
    colony_fw_boot(&fw);
    state.now = 10u;
    kicks = state.kicks;
    colony_fw_poll(&fw);
    CHECK(state.kicks == kicks + 1u, "a quick poll kicks");
    state.now = 100u; /* a heartbeat is due */
    slow_send = 1;
    colony_fw_poll(&fw);
    slow_send = 0;
    CHECK(state.kicks == kicks + 1u, "a poll whose sending overran the budget does not kick");
    colony_fw_poll(&fw);
    CHECK(state.kicks == kicks + 2u, "the next quick poll kicks again");

    /* A reboot shows as one even if the entropy source is stuck. */
    hal = test_hal(&state);
    hal.random16 = stuck_random16;
    CHECK(colony_fw_init(&fw, &hal, &config) == COLONY_OK, "init");
    colony_fw_boot(&fw);
    boot_id = fw.boot_id;
    colony_fw_boot(&fw);
    CHECK(fw.boot_id != boot_id, "a reboot has a new boot id even from a stuck random16");

    /* No hardware watchdog and no stop input: both optional. */
    hal = test_hal(&state);
    hal.kick_watchdog = NULL;
    hal.read_stop_input = NULL;
    CHECK(colony_fw_init(&fw, &hal, &config) == COLONY_OK, "init without the optional HAL functions");
    colony_fw_boot(&fw);
    colony_fw_poll(&fw);

    /* Classic CAN cannot carry the secure frames. */
    config.require_auth = 1u;
    CHECK(colony_fw_init(&fw, &hal, &config) == COLONY_ERR_INVALID, "require_auth on classic CAN is refused");
    config.wire = COLONY_WIRE_CAN_FD;
    CHECK(colony_fw_init(&fw, &hal, &config) == COLONY_ERR_INVALID, "require_auth without a key is refused");
    config.auth_key[0] = 0x5Au; /* an all-zero key is no key */
    CHECK(colony_fw_init(&fw, &hal, &config) == COLONY_OK, "require_auth on CAN FD with a key is taken");
}

static double seconds(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + (double)t.tv_nsec * 1e-9;
}

/* Minimum over batches of the time to handle one command (decode, obey, report, odometry), ns. */
static double time_commands(colony_wire_t wire)
{
    colony_firmware_t fw;
    colony_hal_t hal;
    colony_fw_config_t config;
    test_hal_t state;
    uint8_t payload[COLONY_COMMAND_LENGTH];
    uint8_t frame[COLONY_MAX_FRAME + 1u];
    double best = 1e30;
    unsigned batch, i;
    uint16_t seq = 0u;
    colony_release_t release;
    hal = test_hal(&state);
    colony_fw_default_config(&config, 3u, wire);
    (void)colony_fw_init(&fw, &hal, &config);
    colony_fw_boot(&fw);
    release.boot_id = fw.boot_id;
    release.session = fw.session;
    release.first_seq = 1u;
    (void)colony_release_pack(payload, sizeof payload, 3u, &release);
    deliver(&fw, wire, COLONY_CAN_ID(COLONY_KIND_RELEASE, 3u), payload, COLONY_RELEASE_LENGTH, 0u);
    for (batch = 0u; batch < 30u; ++batch) {
        double start = seconds();
        double took;
        for (i = 0u; i < 1000u; ++i) {
            int n = 0;
            seq = (uint16_t)(seq + 1u);
            command_payload(payload, seq, 0x01u);
            if (wire == COLONY_WIRE_SERIAL) {
                n = colony_frame_encode(frame, sizeof frame, COLONY_KIND_COMMAND, 3u, seq, payload, sizeof payload);
                colony_fw_on_serial(&fw, frame, (size_t)n);
            } else {
                colony_fw_on_can(&fw, COLONY_CAN_ID(COLONY_KIND_COMMAND, 3u), payload, COLONY_COMMAND_LENGTH, 0);
            }
            ++state.now;
        }
        took = (seconds() - start) / 1000.0 * 1e9;
        if (took < best) {
            best = took;
        }
    }
    return best;
}

/* Planted bugs, for the test that checks the sanitizers are in the build at all: a heap read past
 * the end (AddressSanitizer) and a signed overflow (UndefinedBehaviorSanitizer). */
static int planted_overflow(size_t size)
{
    volatile uint8_t *buffer = malloc(size);
    int value;
    if (buffer == NULL) {
        return 0;
    }
    memset((void *)buffer, 1, size);
    value = buffer[size]; /* one past the end */
    free((void *)buffer);
    return value;
}

static int planted_signed_overflow(int steps)
{
    volatile int big = 0x7FFFFFFF;
    return big + steps;
}

int main(int argc, char **argv)
{
    unsigned long steps = argc > 1 ? strtoul(argv[1], NULL, 10) : 20000u;
    rng_state = argc > 2 ? (uint32_t)strtoul(argv[2], NULL, 10) | 1u : 1u;
    if (argc > 3 && strcmp(argv[3], "overflow") == 0) {
        return planted_overflow(COLONY_MAX_FRAME + (size_t)steps);
    }
    if (argc > 3 && strcmp(argv[3], "signed") == 0) {
        return planted_signed_overflow(1 + (int)steps) != 0;
    }
    unit_checks();
    run(COLONY_WIRE_CAN, steps);
    run(COLONY_WIRE_CAN_FD, steps);
    run(COLONY_WIRE_SERIAL, steps);
    serial_isr = 1;
    run(COLONY_WIRE_SERIAL, steps);
    serial_isr = 0;
    printf("steps %lu failures %lu\n", 4u * steps, failures);
    printf("ns_per_command can %.0f\n", time_commands(COLONY_WIRE_CAN));
    printf("ns_per_command serial %.0f\n", time_commands(COLONY_WIRE_SERIAL));
    return failures != 0;
}
