/* The mock colony's hardware layer: colony_firmware.c over plain memory the host process fills in.
 *
 * Built with colony_firmware.c and colony_protocol.c into the shared library that
 * firmware_protocol/mock/c_firmware.py loads (ctypes). The Python side writes the clock, the
 * ranges, odometry and health from the simulated physics, calls the firmware, then reads the
 * applied wheel speeds and the frames the firmware sent from the outbox. Nothing here is called
 * back into Python.
 */

#include "colony_firmware.h"

#include <string.h>

#define OUTBOX_SIZE 512u

typedef struct {
    colony_firmware_t fw;
    uint32_t now_ms;
    uint16_t ranges[COLONY_FW_RANGE_COUNT];
    uint8_t sensor_status;
    int32_t travel_mm[2];
    uint8_t health;
    uint16_t random;
    int16_t wheels[2];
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
    return robot_of(context)->health;
}

static uint16_t hal_random16(void *context)
{
    /* The Python side sets the next boot id; a repeat draws its successor (an LCG step). */
    colony_mock_robot_t *robot = robot_of(context);
    uint16_t value = robot->random;
    robot->random = (uint16_t)(robot->random * 25173u + 13849u);
    return value;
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
    return record(robot_of(context), 0xFFFFu, bytes, length, 0);
}

size_t colony_mock_robot_size(void);
int colony_mock_robot_init(colony_mock_robot_t *robot, uint8_t robot_id, int wire, uint16_t watchdog_ms,
                           uint16_t heartbeat_ms, uint16_t odometry_every, uint16_t schema_hash);
void colony_mock_robot_inputs(colony_mock_robot_t *robot, uint32_t now_ms, const uint16_t *ranges,
                              uint8_t sensor_status, const int32_t *travel_mm, uint8_t health);
void colony_mock_robot_set_random(colony_mock_robot_t *robot, uint16_t random);
colony_firmware_t *colony_mock_robot_firmware(colony_mock_robot_t *robot);
size_t colony_mock_robot_take_outbox(colony_mock_robot_t *robot, uint8_t *out, size_t size);
void colony_mock_robot_state(const colony_mock_robot_t *robot, int32_t *out);

size_t colony_mock_robot_size(void)
{
    return sizeof(colony_mock_robot_t);
}

int colony_mock_robot_init(colony_mock_robot_t *robot, uint8_t robot_id, int wire, uint16_t watchdog_ms,
                           uint16_t heartbeat_ms, uint16_t odometry_every, uint16_t schema_hash)
{
    colony_hal_t hal;
    colony_fw_config_t config;
    memset(robot, 0, sizeof *robot);
    hal.context = robot;
    hal.now_ms = hal_now_ms;
    hal.read_ranges = hal_read_ranges;
    hal.read_sensor_status = hal_read_sensor_status;
    hal.set_wheels = hal_set_wheels;
    hal.read_odometry = hal_read_odometry;
    hal.read_health = hal_read_health;
    hal.random16 = hal_random16;
    hal.send_can = hal_send_can;
    hal.send_serial = hal_send_serial;
    colony_fw_default_config(&config, robot_id, (colony_wire_t)wire);
    config.watchdog_ms = watchdog_ms;
    config.heartbeat_ms = heartbeat_ms;
    config.odometry_every = odometry_every;
    config.schema_hash = schema_hash;
    return colony_fw_init(&robot->fw, &hal, &config);
}

void colony_mock_robot_inputs(colony_mock_robot_t *robot, uint32_t now_ms, const uint16_t *ranges,
                              uint8_t sensor_status, const int32_t *travel_mm, uint8_t health)
{
    robot->now_ms = now_ms;
    memcpy(robot->ranges, ranges, sizeof robot->ranges);
    robot->sensor_status = sensor_status;
    robot->travel_mm[0] = travel_mm[0];
    robot->travel_mm[1] = travel_mm[1];
    robot->health = health;
}

void colony_mock_robot_set_random(colony_mock_robot_t *robot, uint16_t random)
{
    robot->random = random;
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

/* state, errors, boot id, last command seq, commands received, left, right, last obeyed ms,
 * ms until the next event, boots, outbox overflows, frames received, frames dropped. */
void colony_mock_robot_state(const colony_mock_robot_t *robot, int32_t *out)
{
    const colony_firmware_t *fw = &robot->fw;
    out[0] = fw->state;
    out[1] = colony_fw_errors(fw);
    out[2] = fw->boot_id;
    out[3] = fw->last_command_seq;
    out[4] = (int32_t)fw->commands_received;
    out[5] = robot->wheels[0];
    out[6] = robot->wheels[1];
    out[7] = (int32_t)fw->last_obeyed_ms;
    out[8] = (int32_t)colony_fw_ms_until_event(fw);
    out[9] = fw->boots;
    out[10] = (int32_t)robot->outbox_overflows;
    out[11] = (int32_t)fw->counters.frames;
    out[12] = (int32_t)fw->counters.dropped;
}
