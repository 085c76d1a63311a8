/* The colony robot's firmware state machine; see colony_firmware.h for the rules and the HAL. */

#include "colony_firmware.h"

#include <string.h>

#define ODOMETRY_MIN_MM (-8388608L) /* the wire's i24 */
#define ODOMETRY_MAX_MM 8388607L
#define MAX_SPEED_LIMIT 32767u
#define RAW_FRAME (COLONY_FRAME_HEADER + COLONY_MAX_PAYLOAD + COLONY_FRAME_CRC)
#define SIGNED_BYTES 12u /* a secure frame's MAC covers payload bytes 0..11 */

/* a is after b on the wrapping millisecond clock (by less than 2^31 ms). */
static int32_t ms_since(uint32_t now, uint32_t then)
{
    uint32_t delta = now - then;
    return delta > 0x7FFFFFFFu ? -(int32_t)(~delta) - 1 : (int32_t)delta;
}

static uint32_t now_ms(const colony_firmware_t *fw)
{
    return fw->hal.now_ms(fw->hal.context);
}

uint8_t colony_fw_latched(const colony_firmware_t *fw)
{
    return (uint8_t)(fw->state == COLONY_ROBOT_STATE_STOPPED || fw->state == COLONY_ROBOT_STATE_FAULT);
}

static int isr_stop_pending(const colony_firmware_t *fw)
{
    return fw->isr.stops != fw->isr_stops_taken;
}

/* Every wheel command goes through here: a stop an interrupt latched meanwhile brakes again. */
static void set_wheels(colony_firmware_t *fw, int16_t left, int16_t right)
{
    if (isr_stop_pending(fw)) {
        left = 0;
        right = 0;
    }
    fw->speed_mm_s[0] = left;
    fw->speed_mm_s[1] = right;
    fw->hal.set_wheels(fw->hal.context, left, right);
    if ((left != 0 || right != 0) && isr_stop_pending(fw)) {
        fw->speed_mm_s[0] = 0;
        fw->speed_mm_s[1] = 0;
        fw->hal.set_wheels(fw->hal.context, 0, 0);
    }
}

/* Braking is never ramped. */
static void brake(colony_firmware_t *fw)
{
    fw->target_mm_s[0] = 0;
    fw->target_mm_s[1] = 0;
    fw->last_ramp_ms = now_ms(fw);
    set_wheels(fw, 0, 0);
}

uint8_t colony_fw_errors(const colony_firmware_t *fw)
{
    unsigned errors = fw->hardware & (COLONY_FW_HARDWARE_HEALTH & ~COLONY_HEALTH_FLAGS_BUS_ERROR);
    if (fw->watchdog_tripped) {
        errors |= COLONY_HEALTH_FLAGS_WATCHDOG_TRIPPED;
    }
    if (fw->bus_error) {
        errors |= COLONY_HEALTH_FLAGS_BUS_ERROR;
    }
    return (uint8_t)errors;
}

void colony_fw_counters(const colony_firmware_t *fw, colony_fw_counters_t *out)
{
    *out = fw->counters;
    out->frames += fw->isr.stop_frames;
    out->unknown_stops += fw->isr.unknown_stops;
    out->overruns += fw->isr.overruns;
    out->bus_off_count += fw->isr.bus_offs;
}

/* --- sending ---------------------------------------------------------------------------- */

static void send(colony_firmware_t *fw, unsigned kind, const uint8_t *payload, size_t length)
{
    int failed;
    if (fw->config.wire == COLONY_WIRE_SERIAL) {
        uint8_t frame[COLONY_MAX_FRAME + 1u];
        int written = colony_frame_encode(frame, sizeof frame, kind, fw->config.robot_id, fw->frame_seq,
                                          payload, length);
        fw->frame_seq = (uint16_t)(fw->frame_seq + 1u);
        failed = written < 0 || fw->hal.send_serial(fw->hal.context, frame, (size_t)written) != 0;
    } else {
        failed = fw->hal.send_can(fw->hal.context, COLONY_CAN_ID(kind, fw->config.robot_id), payload,
                                  (uint8_t)length, kind == COLONY_KIND_SENSOR_REPORT) != 0;
    }
    if (failed) {
        ++fw->counters.send_failures;
    }
}

static void send_status(colony_firmware_t *fw)
{
    colony_status_t msg;
    uint8_t payload[COLONY_STATUS_LENGTH];
    msg.boot_id = fw->boot_id;
    msg.session = fw->session;
    msg.latch_reason = fw->latch_reason;
    msg.watchdog_trips = (uint8_t)(fw->counters.watchdog_trips & 0x0Fu);
    msg.unknown_stops = (uint8_t)((fw->counters.unknown_stops + fw->isr.unknown_stops) & 0xFFu);
    msg.bus_off_count = (uint8_t)((fw->counters.bus_off_count + fw->isr.bus_offs) & 0xFFu);
    (void)colony_status_pack(payload, sizeof payload, &msg);
    send(fw, COLONY_KIND_STATUS, payload, sizeof payload);
}

static void send_identity(colony_firmware_t *fw)
{
    colony_identity_t msg;
    uint8_t payload[COLONY_IDENTITY_LENGTH];
    msg.unique_id = fw->hal.unique_id(fw->hal.context);
    msg.build_id = fw->config.build_id;
    msg.protocol_version = fw->config.protocol_version;
    (void)colony_identity_pack(payload, sizeof payload, &msg);
    send(fw, COLONY_KIND_IDENTITY, payload, sizeof payload);
}

static void send_counters(colony_firmware_t *fw)
{
    const colony_fw_counters_t *counted = &fw->counters;
    colony_receive_counters_t received;
    colony_safety_counters_t safety;
    uint8_t payload[COLONY_RECEIVE_COUNTERS_LENGTH];
    received.frames = (uint16_t)(counted->frames + fw->isr.stop_frames);
    received.crc_failures = (uint16_t)counted->crc_failures;
    received.length_failures = (uint16_t)counted->length_failures;
    received.overruns = (uint16_t)(counted->overruns + fw->isr.overruns);
    (void)colony_receive_counters_pack(payload, sizeof payload, &received);
    send(fw, COLONY_KIND_RECEIVE_COUNTERS, payload, sizeof payload);
    safety.speed_clamps = (uint16_t)counted->speed_clamps;
    safety.ramp_clamps = (uint16_t)counted->ramp_clamps;
    safety.stale_commands = (uint16_t)counted->stale_commands;
    safety.stale_releases = (uint8_t)counted->stale_releases;
    safety.unauthenticated = (uint8_t)counted->unauthenticated;
    (void)colony_safety_counters_pack(payload, sizeof payload, &safety);
    send(fw, COLONY_KIND_SAFETY_COUNTERS, payload, sizeof payload);
}

/* A heartbeat, then Status and Identity (while latched, or every status_every-th heartbeat) and
 * the counters (every status_every-th heartbeat), in that order. */
static void send_heartbeat(colony_firmware_t *fw, uint8_t state)
{
    colony_heartbeat_t msg;
    uint8_t payload[COLONY_HEARTBEAT_LENGTH];
    uint8_t periodic = 0u;
    msg.protocol_version = fw->config.protocol_version;
    msg.schema_hash = fw->config.schema_hash;
    msg.boot_id = fw->boot_id;
    msg.last_command_seq = fw->newest_seq;
    msg.state = state;
    msg.errors = colony_fw_errors(fw);
    (void)colony_heartbeat_pack(payload, sizeof payload, &msg);
    send(fw, COLONY_KIND_HEARTBEAT, payload, sizeof payload);
    fw->bus_error = 0u; /* reported */
    fw->next_heartbeat_ms = now_ms(fw) + fw->config.heartbeat_ms;
    if (--fw->status_countdown == 0u) {
        fw->status_countdown = fw->config.status_every;
        periodic = 1u;
    }
    if (periodic || colony_fw_latched(fw)) {
        send_status(fw);
        send_identity(fw);
    }
    if (periodic) {
        send_counters(fw);
    }
}

static void send_report(colony_firmware_t *fw, uint16_t seq)
{
    uint16_t r[COLONY_FW_RANGE_COUNT];
    unsigned status = fw->hal.read_sensor_status(fw->hal.context) & COLONY_FW_HARDWARE_STATUS;
    unsigned i;
    fw->hal.read_ranges(fw->hal.context, r);
    for (i = 0u; i < COLONY_FW_RANGE_COUNT; ++i) {
        if (r[i] > COLONY_RANGE_NO_ECHO || (r[i] > COLONY_RANGE_MAX_MM && r[i] < COLONY_RANGE_BLOCKED)) {
            r[i] = COLONY_RANGE_BLOCKED; /* not a code the wire has: a broken reading */
        }
    }
    if (fw->state == COLONY_ROBOT_STATE_RUNNING) {
        status |= COLONY_SENSOR_STATUS_MOTORS_ENABLED;
    }
    if (fw->hardware & COLONY_HEALTH_FLAGS_SENSOR_FAULT) {
        status |= COLONY_SENSOR_STATUS_SENSOR_FAULT;
    }
    if (fw->state == COLONY_ROBOT_STATE_FAULT) {
        status |= COLONY_SENSOR_STATUS_FAULT;
    }
    if (fw->config.wire == COLONY_WIRE_CAN) {
        colony_sensor_low_t low;
        colony_sensor_high_t high;
        uint8_t payload[COLONY_SENSOR_LOW_LENGTH];
        low.seq = seq;
        low.range_0_mm = r[0];
        low.range_1_mm = r[1];
        low.range_2_mm = r[2];
        low.range_3_mm = r[3];
        (void)colony_sensor_low_pack(payload, sizeof payload, &low);
        send(fw, COLONY_KIND_SENSOR_LOW, payload, sizeof payload);
        high.seq = seq;
        high.range_4_mm = r[4];
        high.range_5_mm = r[5];
        high.range_6_mm = r[6];
        high.status = (uint8_t)status;
        (void)colony_sensor_high_pack(payload, sizeof payload, &high);
        send(fw, COLONY_KIND_SENSOR_HIGH, payload, sizeof payload);
    } else {
        colony_sensor_report_t report;
        uint8_t payload[COLONY_SENSOR_REPORT_LENGTH];
        report.seq = seq;
        report.range_0_mm = r[0];
        report.range_1_mm = r[1];
        report.range_2_mm = r[2];
        report.range_3_mm = r[3];
        report.range_4_mm = r[4];
        report.range_5_mm = r[5];
        report.range_6_mm = r[6];
        report.status = (uint8_t)status;
        (void)colony_sensor_report_pack(payload, sizeof payload, &report);
        send(fw, COLONY_KIND_SENSOR_REPORT, payload, sizeof payload);
    }
}

static int32_t odometry_code(int32_t now, int32_t at_boot)
{
    int64_t travel = (int64_t)now - (int64_t)at_boot;
    if (travel > ODOMETRY_MAX_MM) {
        return (int32_t)ODOMETRY_MAX_MM;
    }
    if (travel < ODOMETRY_MIN_MM) {
        return (int32_t)ODOMETRY_MIN_MM;
    }
    return (int32_t)travel;
}

static void send_odometry(colony_firmware_t *fw, uint16_t seq)
{
    colony_odometry_t msg;
    uint8_t payload[COLONY_ODOMETRY_LENGTH];
    int32_t travel[2];
    fw->hal.read_odometry(fw->hal.context, travel);
    msg.seq = seq;
    msg.left_travel_mm = odometry_code(travel[0], fw->travel_at_boot[0]);
    msg.right_travel_mm = odometry_code(travel[1], fw->travel_at_boot[1]);
    (void)colony_odometry_pack(payload, sizeof payload, &msg);
    send(fw, COLONY_KIND_ODOMETRY, payload, sizeof payload);
}

/* --- state ------------------------------------------------------------------------------ */

/* Brake and latch for `reason`; the session moves on when this ends a released state. Returns 1
 * if the state or the reason changed. The caller tells the host. */
static int latch(colony_firmware_t *fw, uint8_t reason)
{
    int changed = !colony_fw_latched(fw) || fw->latch_reason != reason;
    if (!colony_fw_latched(fw)) {
        fw->session = (uint16_t)(fw->session + 1u);
    }
    if (fw->state != COLONY_ROBOT_STATE_FAULT) {
        fw->state = COLONY_ROBOT_STATE_STOPPED;
    }
    fw->latch_reason = reason;
    brake(fw);
    return changed;
}

static void latch_and_tell(colony_firmware_t *fw, uint8_t reason)
{
    (void)latch(fw, reason);
    send_heartbeat(fw, fw->state);
}

/* Read the hardware's health; enter FAULT on a motor fault, and tell the host at once of a new
 * SENSOR_FAULT or LOW_BATTERY (BUS_ERROR waits for the next heartbeat: a bus in trouble is told
 * no more than it must). */
static void check_health(colony_firmware_t *fw)
{
    uint8_t before = colony_fw_errors(fw);
    uint8_t health = (uint8_t)(fw->hal.read_health(fw->hal.context) & COLONY_FW_HARDWARE_HEALTH);
    fw->hardware = health;
    if (health & COLONY_HEALTH_FLAGS_BUS_ERROR) {
        fw->bus_error = 1u;
    }
    if ((health & COLONY_HEALTH_FLAGS_MOTOR_FAULT) && fw->state != COLONY_ROBOT_STATE_FAULT) {
        (void)latch(fw, COLONY_LATCH_MOTOR_FAULT);
        fw->state = COLONY_ROBOT_STATE_FAULT;
        send_heartbeat(fw, fw->state);
        return;
    }
    if ((colony_fw_errors(fw) & ~before & ~COLONY_HEALTH_FLAGS_BUS_ERROR) != 0u) {
        send_heartbeat(fw, fw->state);
    }
}

void colony_fw_service(colony_firmware_t *fw)
{
    if (fw->booted && isr_stop_pending(fw)) {
        fw->isr_stops_taken = fw->isr.stops;
        latch_and_tell(fw, COLONY_LATCH_EMERGENCY_STOP);
    }
}

static void check_stop_input(colony_firmware_t *fw)
{
    if (fw->hal.read_stop_input != NULL && fw->hal.read_stop_input(fw->hal.context)) {
        if (latch(fw, COLONY_LATCH_STOP_INPUT)) {
            send_heartbeat(fw, fw->state);
        }
    }
}

/* Move the applied speeds toward the target by at most ramp_mm_s_per_ms per ms since the last
 * update (at most watchdog_ms of them); returns 1 if the target is reached. */
static int ramp(colony_firmware_t *fw, uint32_t now)
{
    int32_t elapsed = ms_since(now, fw->last_ramp_ms);
    int32_t step;
    int16_t next[2];
    int reached = 1;
    unsigned side;
    if (elapsed < 0) {
        elapsed = 0;
    } else if (elapsed > (int32_t)fw->config.watchdog_ms) {
        elapsed = (int32_t)fw->config.watchdog_ms;
    }
    fw->last_ramp_ms = now;
    step = (int32_t)fw->config.ramp_mm_s_per_ms * elapsed;
    for (side = 0u; side < 2u; ++side) {
        int32_t applied = fw->speed_mm_s[side];
        int32_t change = (int32_t)fw->target_mm_s[side] - applied;
        if (change > step) {
            applied += step;
            reached = 0;
        } else if (change < -step) {
            applied -= step;
            reached = 0;
        } else {
            applied = fw->target_mm_s[side];
        }
        next[side] = (int16_t)applied;
    }
    if (next[0] != fw->speed_mm_s[0] || next[1] != fw->speed_mm_s[1]) {
        set_wheels(fw, next[0], next[1]);
    }
    return reached;
}

static int ramping(const colony_firmware_t *fw)
{
    return fw->speed_mm_s[0] != fw->target_mm_s[0] || fw->speed_mm_s[1] != fw->target_mm_s[1];
}

void colony_fw_default_config(colony_fw_config_t *config, uint8_t robot_id, colony_wire_t wire)
{
    memset(config, 0, sizeof *config);
    config->robot_id = robot_id;
    config->wire = wire;
    config->watchdog_ms = COLONY_FW_DEFAULT_WATCHDOG_MS;
    config->heartbeat_ms = COLONY_FW_DEFAULT_HEARTBEAT_MS;
    config->odometry_every = 1u;
    config->protocol_version = (uint8_t)COLONY_PROTOCOL_VERSION;
    config->schema_hash = (uint16_t)COLONY_SCHEMA_HASH;
    config->max_speed_mm_s = COLONY_FW_DEFAULT_MAX_SPEED_MM_S;
    config->ramp_mm_s_per_ms = COLONY_FW_DEFAULT_RAMP_MM_S_PER_MS;
    config->status_every = COLONY_FW_DEFAULT_STATUS_EVERY;
    config->poll_budget_ms = COLONY_FW_DEFAULT_POLL_BUDGET_MS;
}

int colony_fw_init(colony_firmware_t *fw, const colony_hal_t *hal, const colony_fw_config_t *config)
{
    unsigned i;
    if (config->robot_id < 1u || config->robot_id > COLONY_MAX_ROBOT_ID || config->watchdog_ms == 0u ||
        config->heartbeat_ms == 0u || config->odometry_every == 0u || config->status_every == 0u ||
        config->max_speed_mm_s == 0u || config->max_speed_mm_s > MAX_SPEED_LIMIT ||
        config->ramp_mm_s_per_ms == 0u || config->build_id > COLONY_FW_MAX_BUILD_ID ||
        (config->wire != COLONY_WIRE_CAN && config->wire != COLONY_WIRE_CAN_FD && config->wire != COLONY_WIRE_SERIAL) ||
        (config->require_auth && config->wire == COLONY_WIRE_CAN)) {
        return COLONY_ERR_INVALID;
    }
    if (hal->now_ms == NULL || hal->read_ranges == NULL || hal->read_sensor_status == NULL || hal->set_wheels == NULL ||
        hal->read_odometry == NULL || hal->read_health == NULL || hal->random16 == NULL || hal->unique_id == NULL ||
        (config->wire == COLONY_WIRE_SERIAL ? hal->send_serial == NULL : hal->send_can == NULL)) {
        return COLONY_ERR_INVALID;
    }
    memset(fw, 0, sizeof *fw);
    fw->hal = *hal;
    fw->config = *config;
    for (i = 0u; i < COLONY_AUTH_KEY_BYTES; ++i) {
        fw->has_key = (uint8_t)(fw->has_key | (config->auth_key[i] != 0u));
    }
    if (config->require_auth && !fw->has_key) {
        return COLONY_ERR_INVALID;
    }
    fw->state = COLONY_ROBOT_STATE_BOOT;
    return COLONY_OK;
}

void colony_fw_boot(colony_firmware_t *fw)
{
    uint16_t boot_id = fw->hal.random16(fw->hal.context);
    unsigned tries;
    for (tries = 0u; fw->booted && boot_id == fw->boot_id && tries < 8u; ++tries) {
        boot_id = fw->hal.random16(fw->hal.context);
    }
    if (fw->booted && boot_id == fw->boot_id) {
        boot_id = (uint16_t)(boot_id + 1u); /* a reset must show as a new boot */
    }
    memset(&fw->counters, 0, sizeof fw->counters);
    memset((void *)&fw->isr, 0, sizeof fw->isr);
    fw->isr_stops_taken = 0u;
    fw->boot_id = boot_id;
    fw->session = fw->hal.random16(fw->hal.context);
    fw->booted = 1u;
    ++fw->boots;
    fw->state = COLONY_ROBOT_STATE_STOPPED; /* not released since boot */
    fw->latch_reason = COLONY_LATCH_BOOT;
    fw->watchdog_tripped = 0u;
    fw->bus_error = 0u;
    fw->hardware = 0u;
    fw->has_seq = 0u;
    fw->newest_seq = 0u;
    fw->last_freshness = 0u;
    fw->commands_received = 0u;
    fw->odometry_countdown = fw->config.odometry_every;
    fw->status_countdown = 1u; /* the hello carries Status, Identity and both counters */
    fw->rx_length = 0u;
    fw->rx_overflow = 0u;
    fw->hal.read_odometry(fw->hal.context, fw->travel_at_boot);
    brake(fw);
    send_heartbeat(fw, COLONY_ROBOT_STATE_BOOT); /* the hello, with Status, Identity and the counters */
    check_health(fw);
    check_stop_input(fw);
}

void colony_fw_poll(colony_firmware_t *fw)
{
    uint32_t start, now;
    if (!fw->booted) {
        return;
    }
    start = now_ms(fw);
    colony_fw_service(fw);
    check_health(fw);
    check_stop_input(fw);
    now = now_ms(fw);
    if (fw->state == COLONY_ROBOT_STATE_RUNNING && ms_since(now, fw->last_obeyed_ms) > (int32_t)fw->config.watchdog_ms) {
        fw->watchdog_tripped = 1u;
        ++fw->counters.watchdog_trips;
        latch_and_tell(fw, COLONY_LATCH_WATCHDOG);
    } else {
        if (fw->state == COLONY_ROBOT_STATE_RUNNING && ramping(fw)) {
            (void)ramp(fw, now);
        }
        if (ms_since(now, fw->next_heartbeat_ms) >= 0) {
            uint32_t due = fw->next_heartbeat_ms + fw->config.heartbeat_ms;
            send_heartbeat(fw, fw->state);
            /* on schedule (next = due + period) unless a period or more late */
            fw->next_heartbeat_ms = ms_since(due, now) > 0 ? due : now + fw->config.heartbeat_ms;
        }
    }
    if (fw->hal.kick_watchdog != NULL && ms_since(now_ms(fw), start) <= (int32_t)fw->config.poll_budget_ms) {
        fw->hal.kick_watchdog(fw->hal.context);
    }
}

uint32_t colony_fw_ms_until_event(const colony_firmware_t *fw)
{
    uint32_t now = now_ms(fw);
    int32_t until = ms_since(fw->next_heartbeat_ms, now);
    if (fw->state == COLONY_ROBOT_STATE_RUNNING) {
        int32_t watchdog = ms_since(fw->last_obeyed_ms + fw->config.watchdog_ms + 1u, now);
        if (watchdog < until) {
            until = watchdog;
        }
        if (ramping(fw) && until > 1) {
            until = 1;
        }
    }
    return until > 0 ? (uint32_t)until : 0u;
}

static int16_t clamp_speed(colony_firmware_t *fw, int16_t speed, int *cut)
{
    int32_t limit = (int32_t)fw->config.max_speed_mm_s;
    if (speed > limit) {
        *cut = 1;
        return (int16_t)limit;
    }
    if (speed < -limit) {
        *cut = 1;
        return (int16_t)-limit;
    }
    return speed;
}

static void obey(colony_firmware_t *fw, const colony_command_t *command)
{
    uint32_t now = now_ms(fw);
    fw->last_obeyed_ms = now;
    if (!(command->flags & COLONY_COMMAND_FLAGS_ENABLE)) {
        fw->state = COLONY_ROBOT_STATE_IDLE;
        brake(fw);
    } else {
        int cut = 0;
        fw->state = COLONY_ROBOT_STATE_RUNNING;
        fw->target_mm_s[0] = clamp_speed(fw, command->left_speed_mm_s, &cut);
        fw->target_mm_s[1] = clamp_speed(fw, command->right_speed_mm_s, &cut);
        if (cut) {
            ++fw->counters.speed_clamps;
        }
        if (!ramp(fw, now)) {
            ++fw->counters.ramp_clamps;
        }
    }
}

/* Rule 2 from the freshness check on: `command` checked out (CRC or MAC, length, fields). */
static void on_command(colony_firmware_t *fw, const colony_command_t *command)
{
    uint16_t ahead = (uint16_t)(command->seq - fw->newest_seq);
    if (fw->has_seq && (ahead == 0u || ahead >= 0x8000u)) {
        ++fw->counters.stale_commands; /* a replay or a reordered frame: not obeyed, not answered */
        return;
    }
    fw->newest_seq = command->seq;
    fw->has_seq = 1u;
    check_health(fw);
    check_stop_input(fw);
    ++fw->commands_received;
    if (!colony_fw_latched(fw)) {
        if (command->flags & COLONY_COMMAND_FLAGS_STOP) {
            latch_and_tell(fw, COLONY_LATCH_HOST_STOP);
        } else {
            obey(fw, command);
        }
    }
    send_report(fw, command->seq);
    if (--fw->odometry_countdown == 0u) {
        fw->odometry_countdown = fw->config.odometry_every;
        send_odometry(fw, command->seq);
    }
}

/* Rule 4: `release` checked out (CRC or MAC, length). */
static void on_release(colony_firmware_t *fw, const colony_release_t *release)
{
    check_health(fw);
    check_stop_input(fw);
    if (!colony_fw_latched(fw)) {
        /* a Release acts only on a latch */
    } else if (fw->hal.read_stop_input != NULL && fw->hal.read_stop_input(fw->hal.context)) {
        /* the stop input holds the latch */
    } else if (release->boot_id != fw->boot_id || release->session != fw->session) {
        ++fw->counters.stale_releases;
    } else {
        fw->watchdog_tripped = 0u;
        if (fw->state == COLONY_ROBOT_STATE_STOPPED || !(fw->hardware & COLONY_HEALTH_FLAGS_MOTOR_FAULT)) {
            fw->state = COLONY_ROBOT_STATE_IDLE;
            fw->latch_reason = COLONY_LATCH_NONE;
            fw->newest_seq = (uint16_t)(release->first_seq - 1u);
            fw->has_seq = 1u;
            brake(fw); /* the wheels are held at zero now: the ramp's clock starts here */
        }
    }
    send_status(fw);
}

static void on_emergency_stop(colony_firmware_t *fw, size_t length, uint8_t reason)
{
    if (length != COLONY_EMERGENCY_STOP_LENGTH || reason > COLONY_STOP_REASON_LINK_LOST) {
        ++fw->counters.unknown_stops;
    }
    latch_and_tell(fw, COLONY_LATCH_EMERGENCY_STOP);
}

/* --- receiving -------------------------------------------------------------------------- */

static void refused(colony_firmware_t *fw, int status)
{
    if (status == COLONY_ERR_CHECKSUM) {
        ++fw->counters.crc_failures;
    } else {
        ++fw->counters.length_failures;
    }
}

/* Rule 8: the MAC over identifier, boot id and payload[0:12], then a freshness above the last. */
static int authentic(colony_firmware_t *fw, unsigned kind, const uint8_t *payload, uint32_t freshness, uint32_t mac)
{
    uint8_t signed_bytes[4u + SIGNED_BYTES];
    uint16_t id = COLONY_CAN_ID(kind, fw->config.robot_id);
    signed_bytes[0] = (uint8_t)(id & 0xFFu);
    signed_bytes[1] = (uint8_t)(id >> 8);
    signed_bytes[2] = (uint8_t)(fw->boot_id & 0xFFu);
    signed_bytes[3] = (uint8_t)(fw->boot_id >> 8);
    memcpy(signed_bytes + 4u, payload, SIGNED_BYTES);
    if (!fw->has_key || freshness <= fw->last_freshness ||
        colony_auth_tag(fw->config.auth_key, signed_bytes, sizeof signed_bytes) != mac) {
        ++fw->counters.unauthenticated;
        return 0;
    }
    fw->last_freshness = freshness;
    return 1;
}

/* A host-to-robot frame of `kind` addressed to this robot, any length. */
static void on_payload(colony_firmware_t *fw, unsigned kind, const uint8_t *payload, size_t length)
{
    int status;
    if (kind == COLONY_KIND_COMMAND) {
        colony_command_t command;
        status = colony_command_unpack(&command, fw->config.robot_id, payload, length);
        if (status == COLONY_OK && fw->config.require_auth) {
            ++fw->counters.unauthenticated; /* it checks out, but only a SecureCommand counts */
        } else if (status == COLONY_OK) {
            on_command(fw, &command);
        }
    } else if (kind == COLONY_KIND_RELEASE) {
        colony_release_t release;
        status = colony_release_unpack(&release, fw->config.robot_id, payload, length);
        if (status == COLONY_OK && fw->config.require_auth) {
            ++fw->counters.unauthenticated;
        } else if (status == COLONY_OK) {
            on_release(fw, &release);
        }
    } else if (kind == COLONY_KIND_SECURE_COMMAND) {
        colony_secure_command_t secure;
        status = colony_secure_command_unpack(&secure, payload, length);
        if (status == COLONY_OK && authentic(fw, kind, payload, secure.freshness, secure.mac)) {
            colony_command_t command;
            command.left_speed_mm_s = secure.left_speed_mm_s;
            command.right_speed_mm_s = secure.right_speed_mm_s;
            command.seq = secure.seq;
            command.flags = secure.flags;
            on_command(fw, &command);
        }
    } else if (kind == COLONY_KIND_SECURE_RELEASE) {
        colony_secure_release_t secure;
        status = colony_secure_release_unpack(&secure, payload, length);
        if (status == COLONY_OK && authentic(fw, kind, payload, secure.freshness, secure.mac)) {
            colony_release_t release;
            release.boot_id = secure.boot_id;
            release.session = secure.session;
            release.first_seq = secure.first_seq;
            on_release(fw, &release);
        }
    } else {
        status = COLONY_ERR_UNKNOWN; /* a robot-to-host kind from the host's side */
    }
    if (status != COLONY_OK) {
        refused(fw, status);
    }
}

static int host_to_robot(unsigned kind)
{
    return kind == COLONY_KIND_COMMAND || kind == COLONY_KIND_RELEASE || kind == COLONY_KIND_SECURE_COMMAND ||
           kind == COLONY_KIND_SECURE_RELEASE;
}

void colony_fw_on_can(colony_firmware_t *fw, uint16_t id, const uint8_t *data, uint8_t length, int fd)
{
    unsigned kind = (unsigned)id >> COLONY_ROBOT_ID_BITS;
    if (!fw->booted) {
        return;
    }
    /* No colony_fw_service here: frames queued before a stop the interrupt latched are older
     * than it and are handled first (the wheels stay braked meanwhile); poll then latches. */
    if (id == COLONY_CAN_ID(COLONY_KIND_EMERGENCY_STOP, COLONY_BROADCAST_ID)) {
        /* Whatever its payload: a stop is always safe. */
        ++fw->counters.frames;
        on_emergency_stop(fw, length, length > 0u ? data[0] : 0u);
        return;
    }
    if ((id & COLONY_MAX_ROBOT_ID) != fw->config.robot_id || !host_to_robot(kind)) {
        return; /* another robot's frame, or a robot-to-host frame */
    }
    ++fw->counters.frames;
    if (!fd && (kind == COLONY_KIND_SECURE_COMMAND || kind == COLONY_KIND_SECURE_RELEASE)) {
        ++fw->counters.length_failures; /* 16 bytes: CAN FD only */
        return;
    }
    on_payload(fw, kind, data, length);
}

/* 1 for a serial frame (delimiter excluded) that is an emergency stop to all or to this robot:
 * kind 0 and its CRC-16 checks, whatever its version and payload length (its length and first
 * byte written out); -1 for one to another robot; 0 for any other frame. */
static int serial_stop(uint8_t robot_id, const uint8_t *encoded, size_t length, size_t *payload_length, uint8_t *reason)
{
    uint8_t raw[RAW_FRAME];
    int decoded;
    size_t body;
    if (length > COLONY_MAX_FRAME) {
        return 0;
    }
    decoded = colony_cobs_decode(raw, sizeof raw, encoded, length);
    if (decoded < (int)(COLONY_FRAME_HEADER + COLONY_FRAME_CRC) || raw[1] != COLONY_KIND_EMERGENCY_STOP) {
        return 0;
    }
    body = (size_t)decoded - COLONY_FRAME_CRC;
    if (colony_crc16(raw, body, 0xFFFFu) != (uint16_t)((raw[body] << 8) | raw[body + 1u])) {
        return 0;
    }
    if (raw[2] != COLONY_BROADCAST_ID && raw[2] != robot_id) {
        return -1;
    }
    *payload_length = body - COLONY_FRAME_HEADER;
    *reason = *payload_length > 0u ? raw[COLONY_FRAME_HEADER] : 0u;
    return 1;
}

/* One serial frame (delimiter excluded, at most COLONY_MAX_FRAME bytes): COBS and CRC-16 first
 * (a frame that fails them has no known address: every robot on the line counts it), then the
 * stop, then the address, the protocol version and the payload (this robot's frames only). */
static void on_frame(colony_firmware_t *fw, const uint8_t *encoded, size_t length)
{
    uint8_t raw[RAW_FRAME];
    int decoded = colony_cobs_decode(raw, sizeof raw, encoded, length);
    size_t body;
    unsigned kind;
    if (decoded < (int)(COLONY_FRAME_HEADER + COLONY_FRAME_CRC)) {
        ++fw->counters.frames; /* malformed COBS, or shorter than a header and CRC */
        ++fw->counters.length_failures;
        return;
    }
    body = (size_t)decoded - COLONY_FRAME_CRC;
    if (colony_crc16(raw, body, 0xFFFFu) != (uint16_t)((raw[body] << 8) | raw[body + 1u])) {
        ++fw->counters.frames;
        ++fw->counters.crc_failures;
        return;
    }
    kind = raw[1];
    if (kind == COLONY_KIND_EMERGENCY_STOP && (raw[2] == COLONY_BROADCAST_ID || raw[2] == fw->config.robot_id)) {
        if (!fw->isr.serial_used) {
            ++fw->counters.frames;
            on_emergency_stop(fw, body - COLONY_FRAME_HEADER, body > COLONY_FRAME_HEADER ? raw[COLONY_FRAME_HEADER] : 0u);
        } else { /* the interrupt braked and counted it; latch here, in the stream's order */
            if (isr_stop_pending(fw)) {
                ++fw->isr_stops_taken;
            }
            latch_and_tell(fw, COLONY_LATCH_EMERGENCY_STOP);
        }
        return;
    }
    if (raw[2] != fw->config.robot_id || !host_to_robot(kind)) {
        return; /* another robot's frame on a shared line, or a robot-to-host frame */
    }
    ++fw->counters.frames;
    if (raw[0] != COLONY_PROTOCOL_VERSION) {
        ++fw->counters.length_failures;
        return;
    }
    on_payload(fw, kind, raw + COLONY_FRAME_HEADER, body - COLONY_FRAME_HEADER);
}

void colony_fw_on_serial(colony_firmware_t *fw, const uint8_t *bytes, size_t length)
{
    size_t i;
    if (!fw->booted) {
        return;
    }
    for (i = 0u; i < length; ++i) { /* no colony_fw_service first: see colony_fw_on_can */
        uint8_t byte = bytes[i];
        if (byte == 0u) {
            if (fw->rx_overflow) {
                ++fw->counters.overruns; /* never received whole: not a frame */
            } else if (fw->rx_length > 0u) {
                on_frame(fw, fw->rx, fw->rx_length);
            }
            fw->rx_length = 0u;
            fw->rx_overflow = 0u;
        } else if (fw->rx_length < sizeof fw->rx) {
            fw->rx[fw->rx_length++] = byte;
        } else {
            fw->rx_overflow = 1u; /* longer than any frame: dropped at the next delimiter */
        }
    }
}

/* --- interrupts ------------------------------------------------------------------------- */

void colony_fw_stop_from_isr(colony_firmware_t *fw)
{
    fw->hal.set_wheels(fw->hal.context, 0, 0);
    fw->isr.stops = fw->isr.stops + 1u;
}

static void isr_stop_frame(colony_firmware_t *fw, size_t length, uint8_t reason)
{
    fw->isr.stop_frames = fw->isr.stop_frames + 1u;
    if (length != COLONY_EMERGENCY_STOP_LENGTH || reason > COLONY_STOP_REASON_LINK_LOST) {
        fw->isr.unknown_stops = fw->isr.unknown_stops + 1u;
    }
    colony_fw_stop_from_isr(fw);
}

int colony_fw_can_isr(colony_firmware_t *fw, uint16_t id, const uint8_t *data, uint8_t length)
{
    if (!fw->booted || id != COLONY_CAN_ID(COLONY_KIND_EMERGENCY_STOP, COLONY_BROADCAST_ID)) {
        return 0;
    }
    isr_stop_frame(fw, length, length > 0u ? data[0] : 0u);
    return 1;
}

void colony_fw_serial_isr(colony_firmware_t *fw, const uint8_t *bytes, size_t length)
{
    size_t i;
    if (!fw->booted) {
        return;
    }
    fw->isr.serial_used = 1u;
    for (i = 0u; i < length; ++i) {
        uint8_t byte = bytes[i];
        uint8_t at = fw->isr.rx_length;
        if (byte == 0u) {
            uint8_t frame[COLONY_MAX_FRAME];
            size_t stop_length;
            uint8_t reason;
            unsigned k;
            for (k = 0u; k < at; ++k) {
                frame[k] = fw->isr.rx[k];
            }
            if (!fw->isr.rx_overflow && at > 0u &&
                serial_stop(fw->config.robot_id, frame, at, &stop_length, &reason) > 0) {
                isr_stop_frame(fw, stop_length, reason);
            }
            fw->isr.rx_length = 0u;
            fw->isr.rx_overflow = 0u;
        } else if (at < COLONY_MAX_FRAME) {
            fw->isr.rx[at] = byte;
            fw->isr.rx_length = (uint8_t)(at + 1u);
        } else {
            fw->isr.rx_overflow = 1u;
        }
    }
}

void colony_fw_note_overrun(colony_firmware_t *fw, uint32_t frames)
{
    fw->isr.overruns = fw->isr.overruns + frames;
}

void colony_fw_note_bus_off(colony_firmware_t *fw)
{
    fw->isr.bus_offs = fw->isr.bus_offs + 1u;
}
