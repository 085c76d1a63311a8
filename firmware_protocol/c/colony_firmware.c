/* The colony robot's firmware state machine; see colony_firmware.h for the rules and the HAL. */

#include "colony_firmware.h"

#include <string.h>

#define ODOMETRY_MIN_MM (-8388608L) /* the wire's i24 */
#define ODOMETRY_MAX_MM 8388607L

/* a is after b on the wrapping millisecond clock (by less than 2^31 ms). */
static int32_t ms_since(uint32_t now, uint32_t then)
{
    uint32_t delta = now - then;
    return delta > 0x7FFFFFFFu ? -(int32_t)(~delta) - 1 : (int32_t)delta;
}

static uint8_t latched(const colony_firmware_t *fw)
{
    return (uint8_t)(fw->state == COLONY_ROBOT_STATE_STOPPED || fw->state == COLONY_ROBOT_STATE_FAULT);
}

static void set_wheels(colony_firmware_t *fw, int16_t left, int16_t right)
{
    fw->speed_mm_s[0] = left;
    fw->speed_mm_s[1] = right;
    fw->hal.set_wheels(fw->hal.context, left, right);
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

static void send_heartbeat(colony_firmware_t *fw, uint8_t state)
{
    colony_heartbeat_t msg;
    uint8_t payload[COLONY_HEARTBEAT_LENGTH];
    msg.protocol_version = fw->config.protocol_version;
    msg.schema_hash = fw->config.schema_hash;
    msg.boot_id = fw->boot_id;
    msg.last_command_seq = fw->last_command_seq;
    msg.state = state;
    msg.errors = colony_fw_errors(fw);
    (void)colony_heartbeat_pack(payload, sizeof payload, &msg);
    send(fw, COLONY_KIND_HEARTBEAT, payload, sizeof payload);
    fw->bus_error = 0u; /* reported */
    fw->next_heartbeat_ms = fw->hal.now_ms(fw->hal.context) + fw->config.heartbeat_ms;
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

static void latch(colony_firmware_t *fw)
{
    if (fw->state != COLONY_ROBOT_STATE_FAULT) {
        fw->state = COLONY_ROBOT_STATE_STOPPED;
    }
    set_wheels(fw, 0, 0);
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
        fw->state = COLONY_ROBOT_STATE_FAULT;
        set_wheels(fw, 0, 0);
        send_heartbeat(fw, fw->state);
        return;
    }
    if ((colony_fw_errors(fw) & ~before & ~COLONY_HEALTH_FLAGS_BUS_ERROR) != 0u) {
        send_heartbeat(fw, fw->state);
    }
}

void colony_fw_default_config(colony_fw_config_t *config, uint8_t robot_id, colony_wire_t wire)
{
    config->robot_id = robot_id;
    config->wire = wire;
    config->watchdog_ms = COLONY_FW_DEFAULT_WATCHDOG_MS;
    config->heartbeat_ms = COLONY_FW_DEFAULT_HEARTBEAT_MS;
    config->odometry_every = 1u;
    config->protocol_version = (uint8_t)COLONY_PROTOCOL_VERSION;
    config->schema_hash = (uint16_t)COLONY_SCHEMA_HASH;
}

int colony_fw_init(colony_firmware_t *fw, const colony_hal_t *hal, const colony_fw_config_t *config)
{
    if (config->robot_id < 1u || config->robot_id > COLONY_MAX_ROBOT_ID || config->watchdog_ms == 0u ||
        config->heartbeat_ms == 0u || config->odometry_every == 0u ||
        (config->wire != COLONY_WIRE_CAN && config->wire != COLONY_WIRE_CAN_FD && config->wire != COLONY_WIRE_SERIAL)) {
        return COLONY_ERR_INVALID;
    }
    if (hal->now_ms == NULL || hal->read_ranges == NULL || hal->read_sensor_status == NULL || hal->set_wheels == NULL ||
        hal->read_odometry == NULL || hal->read_health == NULL || hal->random16 == NULL ||
        (config->wire == COLONY_WIRE_SERIAL ? hal->send_serial == NULL : hal->send_can == NULL)) {
        return COLONY_ERR_INVALID;
    }
    memset(fw, 0, sizeof *fw);
    fw->hal = *hal;
    fw->config = *config;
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
    fw->boot_id = boot_id;
    fw->booted = 1u;
    ++fw->boots;
    fw->state = COLONY_ROBOT_STATE_BOOT;
    fw->watchdog_tripped = 0u;
    fw->bus_error = 0u;
    fw->hardware = 0u;
    fw->last_command_seq = 0u;
    fw->commands_received = 0u;
    fw->rx_length = 0u;
    fw->rx_overflow = 0u;
    fw->hal.read_odometry(fw->hal.context, fw->travel_at_boot);
    set_wheels(fw, 0, 0);
    send_heartbeat(fw, COLONY_ROBOT_STATE_BOOT); /* the hello */
    latch(fw); /* not enabled since boot: only a command with CLEAR_FAULTS releases it */
    check_health(fw);
}

void colony_fw_poll(colony_firmware_t *fw)
{
    uint32_t now;
    if (!fw->booted) {
        return;
    }
    check_health(fw);
    now = fw->hal.now_ms(fw->hal.context);
    if (fw->state == COLONY_ROBOT_STATE_RUNNING && ms_since(now, fw->last_obeyed_ms) > (int32_t)fw->config.watchdog_ms) {
        fw->watchdog_tripped = 1u;
        latch(fw);
        send_heartbeat(fw, fw->state);
    } else if (ms_since(now, fw->next_heartbeat_ms) >= 0) {
        uint32_t due = fw->next_heartbeat_ms + fw->config.heartbeat_ms;
        send_heartbeat(fw, fw->state);
        /* on schedule (next = due + period) unless a period or more late */
        fw->next_heartbeat_ms = ms_since(due, now) > 0 ? due : now + fw->config.heartbeat_ms;
    }
}

uint32_t colony_fw_ms_until_event(const colony_firmware_t *fw)
{
    uint32_t now = fw->hal.now_ms(fw->hal.context);
    int32_t until = ms_since(fw->next_heartbeat_ms, now);
    if (fw->state == COLONY_ROBOT_STATE_RUNNING) {
        int32_t watchdog = ms_since(fw->last_obeyed_ms + fw->config.watchdog_ms + 1u, now);
        if (watchdog < until) {
            until = watchdog;
        }
    }
    return until > 0 ? (uint32_t)until : 0u;
}

static void obey(colony_firmware_t *fw, const colony_command_t *command)
{
    fw->last_command_seq = command->seq;
    fw->last_obeyed_ms = fw->hal.now_ms(fw->hal.context);
    if ((command->flags & COLONY_COMMAND_FLAGS_STOP) || !(command->flags & COLONY_COMMAND_FLAGS_ENABLE)) {
        fw->state = COLONY_ROBOT_STATE_IDLE;
        set_wheels(fw, 0, 0);
    } else {
        fw->state = COLONY_ROBOT_STATE_RUNNING;
        set_wheels(fw, command->left_speed_mm_s, command->right_speed_mm_s);
    }
}

static void on_command(colony_firmware_t *fw, const colony_command_t *command)
{
    check_health(fw);
    ++fw->commands_received;
    if (command->flags & COLONY_COMMAND_FLAGS_CLEAR_FAULTS) {
        fw->watchdog_tripped = 0u;
        if (fw->state == COLONY_ROBOT_STATE_STOPPED ||
            (fw->state == COLONY_ROBOT_STATE_FAULT && !(fw->hardware & COLONY_HEALTH_FLAGS_MOTOR_FAULT))) {
            fw->state = COLONY_ROBOT_STATE_IDLE;
        }
    }
    if (!latched(fw)) {
        obey(fw, command);
    }
    send_report(fw, command->seq);
    if (fw->commands_received % fw->config.odometry_every == 0u) {
        send_odometry(fw, command->seq);
    }
}

static void on_emergency_stop(colony_firmware_t *fw)
{
    latch(fw);
    send_heartbeat(fw, fw->state);
}

/* --- receiving -------------------------------------------------------------------------- */

void colony_fw_on_can(colony_firmware_t *fw, uint16_t id, const uint8_t *data, uint8_t length, int fd)
{
    colony_command_t command;
    (void)fd;
    if (!fw->booted) {
        return;
    }
    if (id == COLONY_CAN_ID(COLONY_KIND_EMERGENCY_STOP, COLONY_BROADCAST_ID)) {
        /* Whatever its payload: a stop is always safe. */
        ++fw->counters.frames;
        on_emergency_stop(fw);
        return;
    }
    if (id != COLONY_CAN_ID(COLONY_KIND_COMMAND, fw->config.robot_id)) {
        return; /* another robot's frame, or a robot-to-host frame */
    }
    ++fw->counters.frames;
    if (colony_command_unpack(&command, fw->config.robot_id, data, length) != COLONY_OK) {
        ++fw->counters.dropped; /* a damaged command is answered by nothing: the host counts it missing */
        return;
    }
    on_command(fw, &command);
}

static void on_frame(colony_firmware_t *fw, const uint8_t *encoded, size_t length)
{
    colony_frame_t frame;
    int status = colony_frame_decode(&frame, encoded, length);
    if (status == COLONY_OK && frame.robot_id != fw->config.robot_id && frame.robot_id != COLONY_BROADCAST_ID) {
        return; /* another robot's frame on a shared line */
    }
    ++fw->counters.frames;
    if (status != COLONY_OK) {
        ++fw->counters.dropped;
        return;
    }
    if (frame.kind == COLONY_KIND_EMERGENCY_STOP) {
        colony_emergency_stop_t stop;
        if (colony_emergency_stop_unpack(&stop, frame.payload, frame.length) != COLONY_OK) {
            ++fw->counters.dropped;
            return;
        }
        on_emergency_stop(fw);
    } else if (frame.kind == COLONY_KIND_COMMAND) {
        colony_command_t command;
        if (colony_command_unpack(&command, fw->config.robot_id, frame.payload, frame.length) != COLONY_OK) {
            ++fw->counters.dropped;
            return;
        }
        on_command(fw, &command);
    }
}

void colony_fw_on_serial(colony_firmware_t *fw, const uint8_t *bytes, size_t length)
{
    size_t i;
    if (!fw->booted) {
        return;
    }
    for (i = 0u; i < length; ++i) {
        uint8_t byte = bytes[i];
        if (byte == 0u) {
            if (!fw->rx_overflow && fw->rx_length > 0u) {
                on_frame(fw, fw->rx, fw->rx_length);
            } else if (fw->rx_overflow) {
                ++fw->counters.dropped;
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
