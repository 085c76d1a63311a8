/* The mock colony's hardware layer: colony_firmware.c over plain memory the host process fills in.
 *
 * Built with colony_firmware.c, colony_auth.c and colony_protocol.c into the shared library that
 * firmware_protocol/mock/c_firmware.py loads (ctypes). The Python side writes the clock, the
 * ranges, odometry, health and the stop input from the simulated physics, calls the firmware,
 * then reads the applied wheel speeds and the frames the firmware sent from the outbox. Nothing
 * here is called back into Python.
 *
 * Received frames go the way the example HAL's do: the receive "interrupt"
 * (colony_mock_robot_can_rx / _serial_rx) hands each to colony_fw_can_isr / colony_fw_serial_isr
 * first, then queues it in a ring that drops (and reports) what does not fit; the "main loop"
 * (colony_mock_robot_drain) empties the ring into colony_fw_on_can / colony_fw_on_serial unless
 * the test holds it. A HAL call can be made to take long: the next read_health moves the clock on
 * by hang_ms, as a bus that locks up for that long would.
 */

#include "colony_firmware.h"

#include <string.h>

#define OUTBOX_SIZE 1024u
#define RX_FRAMES 16u
#define RX_BYTES 256u
#define SERIAL_ID 0xFFFFu

typedef struct {
    uint16_t id;
    uint8_t length;
    uint8_t fd;
    uint8_t data[64];
} mock_rx_frame_t;

typedef struct {
    colony_firmware_t fw;
    uint32_t now_ms;
    uint16_t ranges[COLONY_FW_RANGE_COUNT];
    uint8_t sensor_status;
    int32_t travel_mm[2];
    uint8_t health;
    uint8_t stop_input;
    uint8_t hold_rx;
    uint16_t random;
    uint32_t unique_id;
    uint32_t hang_ms;
    uint32_t last_kick_ms;
    uint32_t kicks;
    int16_t wheels[2];
    mock_rx_frame_t rx[RX_FRAMES];
    uint8_t rx_count;
    uint8_t rx_bytes[RX_BYTES];
    size_t rx_bytes_length;
    /* Records of [length u8][fd u8][id u16 LE][bytes...]; id 0xFFFF marks serial bytes. */
    uint8_t outbox[OUTBOX_SIZE];
    size_t outbox_length;
    uint32_t outbox_overflows;
} colony_mock_robot_t;

static colony_mock_robot_t *robot_of(void *context)
{
    return (colony_mock_robot_t *)context;
}

static uint32_t hal_now_ms(void *context)
{
    return robot_of(context)->now_ms;
}

static void hal_read_ranges(void *context, uint16_t codes[COLONY_FW_RANGE_COUNT])
{
    memcpy(codes, robot_of(context)->ranges, sizeof robot_of(context)->ranges);
}

static uint8_t hal_read_sensor_status(void *context)
{
    return robot_of(context)->sensor_status;
}

static void hal_set_wheels(void *context, int16_t left_mm_s, int16_t right_mm_s)
{
    robot_of(context)->wheels[0] = left_mm_s;
    robot_of(context)->wheels[1] = right_mm_s;
}

static void hal_read_odometry(void *context, int32_t travel_mm[2])
{
    travel_mm[0] = robot_of(context)->travel_mm[0];
    travel_mm[1] = robot_of(context)->travel_mm[1];
}

static uint8_t hal_read_health(void *context)
{
    colony_mock_robot_t *robot = robot_of(context);
    robot->now_ms += robot->hang_ms; /* the call returns hang_ms later */
    robot->hang_ms = 0u;
    return robot->health;
}

static uint16_t hal_random16(void *context)
{
    /* The Python side sets the next boot id; later draws are an LCG's steps. */
    colony_mock_robot_t *robot = robot_of(context);
    uint16_t value = robot->random;
    robot->random = (uint16_t)(robot->random * 25173u + 13849u);
    return value;
}

static uint32_t hal_unique_id(void *context)
{
    return robot_of(context)->unique_id;
}

static void hal_kick_watchdog(void *context)
{
    colony_mock_robot_t *robot = robot_of(context);
    robot->last_kick_ms = robot->now_ms;
    ++robot->kicks;
}

static int hal_read_stop_input(void *context)
{
    return robot_of(context)->stop_input;
}

static int record(colony_mock_robot_t *robot, uint16_t id, const uint8_t *data, size_t length, int fd)
{
    if (length > 255u || robot->outbox_length + 4u + length > OUTBOX_SIZE) {
        ++robot->outbox_overflows;
        return -1;
    }
    robot->outbox[robot->outbox_length] = (uint8_t)length;
    robot->outbox[robot->outbox_length + 1u] = (uint8_t)(fd ? 1u : 0u);
    robot->outbox[robot->outbox_length + 2u] = (uint8_t)(id & 0xFFu);
    robot->outbox[robot->outbox_length + 3u] = (uint8_t)(id >> 8);
    memcpy(robot->outbox + robot->outbox_length + 4u, data, length);
    robot->outbox_length += 4u + length;
    return 0;
}

static int hal_send_can(void *context, uint16_t id, const uint8_t *data, uint8_t length, int fd)
{
    return record(robot_of(context), id, data, length, fd);
}

static int hal_send_serial(void *context, const uint8_t *bytes, size_t length)
{
    return record(robot_of(context), SERIAL_ID, bytes, length, 0);
}

size_t colony_mock_robot_size(void);
int colony_mock_robot_init(colony_mock_robot_t *robot, uint8_t robot_id, int wire, uint16_t watchdog_ms,
                           uint16_t heartbeat_ms, uint16_t odometry_every, uint16_t schema_hash,
                           uint8_t protocol_version, uint16_t max_speed_mm_s, uint16_t ramp_mm_s_per_ms,
                           uint16_t status_every, uint16_t poll_budget_ms, uint32_t build_id, const uint8_t *auth_key,
                           uint8_t require_auth, uint32_t unique_id);
void colony_mock_robot_inputs(colony_mock_robot_t *robot, uint32_t now_ms, const uint16_t *ranges,
                              uint8_t sensor_status, const int32_t *travel_mm, uint8_t health, uint8_t stop_input);
void colony_mock_robot_set_random(colony_mock_robot_t *robot, uint16_t random);
void colony_mock_robot_hang(colony_mock_robot_t *robot, uint32_t ms);
void colony_mock_robot_hold(colony_mock_robot_t *robot, uint8_t hold);
void colony_mock_robot_can_rx(colony_mock_robot_t *robot, uint16_t id, const uint8_t *data, uint8_t length, int fd);
void colony_mock_robot_serial_rx(colony_mock_robot_t *robot, const uint8_t *bytes, size_t length);
void colony_mock_robot_drain(colony_mock_robot_t *robot);
colony_firmware_t *colony_mock_robot_firmware(colony_mock_robot_t *robot);
size_t colony_mock_robot_take_outbox(colony_mock_robot_t *robot, uint8_t *out, size_t size);
void colony_mock_robot_state(const colony_mock_robot_t *robot, uint32_t *out);

size_t colony_mock_robot_size(void)
{
    return sizeof(colony_mock_robot_t);
}

int colony_mock_robot_init(colony_mock_robot_t *robot, uint8_t robot_id, int wire, uint16_t watchdog_ms,
                           uint16_t heartbeat_ms, uint16_t odometry_every, uint16_t schema_hash,
                           uint8_t protocol_version, uint16_t max_speed_mm_s, uint16_t ramp_mm_s_per_ms,
                           uint16_t status_every, uint16_t poll_budget_ms, uint32_t build_id, const uint8_t *auth_key,
                           uint8_t require_auth, uint32_t unique_id)
{
    colony_hal_t hal;
    colony_fw_config_t config;
    memset(robot, 0, sizeof *robot);
    robot->unique_id = unique_id;
    hal.context = robot;
    hal.now_ms = hal_now_ms;
    hal.read_ranges = hal_read_ranges;
    hal.read_sensor_status = hal_read_sensor_status;
    hal.set_wheels = hal_set_wheels;
    hal.read_odometry = hal_read_odometry;
    hal.read_health = hal_read_health;
    hal.random16 = hal_random16;
    hal.unique_id = hal_unique_id;
    hal.send_can = hal_send_can;
    hal.send_serial = hal_send_serial;
    hal.kick_watchdog = hal_kick_watchdog;
    hal.read_stop_input = hal_read_stop_input;
    colony_fw_default_config(&config, robot_id, (colony_wire_t)wire);
    config.watchdog_ms = watchdog_ms;
    config.heartbeat_ms = heartbeat_ms;
    config.odometry_every = odometry_every;
    config.schema_hash = schema_hash;
    config.protocol_version = protocol_version;
    config.max_speed_mm_s = max_speed_mm_s;
    config.ramp_mm_s_per_ms = ramp_mm_s_per_ms;
    config.status_every = status_every;
    config.poll_budget_ms = poll_budget_ms;
    config.build_id = build_id;
    memcpy(config.auth_key, auth_key, COLONY_AUTH_KEY_BYTES);
    config.require_auth = require_auth;
    return colony_fw_init(&robot->fw, &hal, &config);
}

void colony_mock_robot_inputs(colony_mock_robot_t *robot, uint32_t now_ms, const uint16_t *ranges,
                              uint8_t sensor_status, const int32_t *travel_mm, uint8_t health, uint8_t stop_input)
{
    robot->now_ms = now_ms;
    memcpy(robot->ranges, ranges, sizeof robot->ranges);
    robot->sensor_status = sensor_status;
    robot->travel_mm[0] = travel_mm[0];
    robot->travel_mm[1] = travel_mm[1];
    robot->health = health;
    robot->stop_input = stop_input;
}

void colony_mock_robot_set_random(colony_mock_robot_t *robot, uint16_t random)
{
    robot->random = random;
}

/* The next HAL call that reads the hardware (read_health, at every poll) takes `ms`. */
void colony_mock_robot_hang(colony_mock_robot_t *robot, uint32_t ms)
{
    robot->hang_ms = ms;
}

/* While held, the main loop does not empty the receive ring (it is busy elsewhere). */
void colony_mock_robot_hold(colony_mock_robot_t *robot, uint8_t hold)
{
    robot->hold_rx = hold;
}

void colony_mock_robot_can_rx(colony_mock_robot_t *robot, uint16_t id, const uint8_t *data, uint8_t length, int fd)
{
    mock_rx_frame_t *slot;
    if (colony_fw_can_isr(&robot->fw, id, data, length)) {
        return;
    }
    if (robot->rx_count == RX_FRAMES || length > sizeof slot->data) {
        colony_fw_note_overrun(&robot->fw, 1u);
        return;
    }
    slot = &robot->rx[robot->rx_count++];
    slot->id = id;
    slot->length = length;
    slot->fd = (uint8_t)(fd ? 1u : 0u);
    memcpy(slot->data, data, length);
}

void colony_mock_robot_serial_rx(colony_mock_robot_t *robot, const uint8_t *bytes, size_t length)
{
    colony_fw_serial_isr(&robot->fw, bytes, length);
    if (length > RX_BYTES - robot->rx_bytes_length) {
        colony_fw_note_overrun(&robot->fw, 1u);
        return;
    }
    memcpy(robot->rx_bytes + robot->rx_bytes_length, bytes, length);
    robot->rx_bytes_length += length;
}

void colony_mock_robot_drain(colony_mock_robot_t *robot)
{
    uint8_t i;
    if (robot->hold_rx) {
        return;
    }
    for (i = 0u; i < robot->rx_count; ++i) {
        colony_fw_on_can(&robot->fw, robot->rx[i].id, robot->rx[i].data, robot->rx[i].length, robot->rx[i].fd);
    }
    robot->rx_count = 0u;
    if (robot->rx_bytes_length > 0u) {
        colony_fw_on_serial(&robot->fw, robot->rx_bytes, robot->rx_bytes_length);
        robot->rx_bytes_length = 0u;
    }
    colony_fw_service(&robot->fw);
}

colony_firmware_t *colony_mock_robot_firmware(colony_mock_robot_t *robot)
{
    return &robot->fw;
}

/* Copy the outbox to `out` and empty it; returns the bytes copied (the whole outbox, or 0 if it does not fit). */
size_t colony_mock_robot_take_outbox(colony_mock_robot_t *robot, uint8_t *out, size_t size)
{
    size_t length = robot->outbox_length;
    if (length > size) {
        return 0u;
    }
    memcpy(out, robot->outbox, length);
    robot->outbox_length = 0u;
    return length;
}

/* state, errors, boot id, newest seq, commands received, left, right, last obeyed ms, ms until
 * the next event, boots, outbox overflows, session, latch reason, hardware, last kick ms, kicks,
 * frames queued, then the 13 counters in colony_fw_counters_t's order. */
void colony_mock_robot_state(const colony_mock_robot_t *robot, uint32_t *out)
{
    const colony_firmware_t *fw = &robot->fw;
    colony_fw_counters_t counted;
    out[0] = fw->state;
    out[1] = colony_fw_errors(fw);
    out[2] = fw->boot_id;
    out[3] = fw->newest_seq;
    out[4] = fw->commands_received;
    out[5] = (uint32_t)(int32_t)robot->wheels[0];
    out[6] = (uint32_t)(int32_t)robot->wheels[1];
    out[7] = fw->last_obeyed_ms;
    out[8] = colony_fw_ms_until_event(fw);
    out[9] = fw->boots;
    out[10] = robot->outbox_overflows;
    out[11] = fw->session;
    out[12] = fw->latch_reason;
    out[13] = fw->hardware;
    out[14] = robot->last_kick_ms;
    out[15] = robot->kicks;
    out[16] = robot->rx_count;
    colony_fw_counters(fw, &counted);
    out[17] = counted.frames;
    out[18] = counted.crc_failures;
    out[19] = counted.length_failures;
    out[20] = counted.overruns;
    out[21] = counted.speed_clamps;
    out[22] = counted.ramp_clamps;
    out[23] = counted.stale_commands;
    out[24] = counted.stale_releases;
    out[25] = counted.unauthenticated;
    out[26] = counted.unknown_stops;
    out[27] = counted.watchdog_trips;
    out[28] = counted.bus_off_count;
    out[29] = counted.send_failures;
}
