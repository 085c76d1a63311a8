/* The colony robot's firmware: the protocol's state machine, in portable C99.
 *
 * No heap, no floating point, fixed-size buffers; everything it touches is in one
 * colony_firmware_t the caller owns. The robot team fills in a colony_hal_t (a clock in ms,
 * the 7 range sensors, the two wheels, odometry, health, and a way to send a CAN frame or
 * serial bytes) and calls, from its main loop:
 *
 *     colony_fw_init(&fw, &hal, &config);   once
 *     colony_fw_boot(&fw);                   at power-up (sends the BOOT heartbeat)
 *     colony_fw_on_can(&fw, ...)             for every CAN frame received, or
 *     colony_fw_on_serial(&fw, bytes, n)     for every chunk of serial bytes received
 *     colony_fw_poll(&fw);                   at least every millisecond or two: watchdog,
 *                                            heartbeats, health
 *
 * The rules (docs/bridge.md, "Robot firmware") are those of the Python mock firmware,
 * firmware_protocol/mock/firmware.py, and the mock colony runs this code in its place to hold it
 * to the same tests:
 *
 * - Boot: new boot id, odometry from zero, wheels off, BOOT heartbeat, then latched STOPPED.
 * - Every command to this robot is answered by a sensor report of its seq (two halves on classic
 *   CAN), obeyed or not, and every odometry_every-th by an odometry of the same seq.
 * - Latch (boot, emergency stop, watchdog): wheels at zero, only CLEAR_FAULTS is obeyed.
 *   FAULT (the hardware reports MOTOR_FAULT): the same, and CLEAR_FAULTS leaves it only once the
 *   hardware no longer reports the fault.
 * - Watchdog: RUNNING with no obeyed command for watchdog_ms stops the wheels, latches STOPPED
 *   with WATCHDOG_TRIPPED and sends a heartbeat at once.
 *
 * Reply-time budget: colony_fw_on_can / colony_fw_on_serial hand a command's replies to the
 * HAL's send function before they return, after a fixed amount of work (no loop depends on
 * anything but the frame's fixed size); see docs/bridge.md for the budget and its measurement.
 */

#ifndef COLONY_FIRMWARE_H
#define COLONY_FIRMWARE_H

#include <stddef.h>
#include <stdint.h>

#include "colony_protocol.h"

#ifdef __cplusplus
extern "C" {
#endif

#define COLONY_FW_RANGE_COUNT 7u
#define COLONY_FW_DEFAULT_WATCHDOG_MS 100u
#define COLONY_FW_DEFAULT_HEARTBEAT_MS 100u
/* Health bits the hardware reports through read_health (WATCHDOG_TRIPPED is the firmware's own). */
#define COLONY_FW_HARDWARE_HEALTH (COLONY_HEALTH_FLAGS_MOTOR_FAULT | COLONY_HEALTH_FLAGS_SENSOR_FAULT | \
                                   COLONY_HEALTH_FLAGS_LOW_BATTERY | COLONY_HEALTH_FLAGS_BUS_ERROR)
/* Sensor status bits the hardware reports through read_sensor_status. */
#define COLONY_FW_HARDWARE_STATUS (COLONY_SENSOR_STATUS_BUMPER | COLONY_SENSOR_STATUS_STALE)

typedef enum {
    COLONY_WIRE_CAN = 0,    /* classic CAN: a sensor report goes out as SensorLow + SensorHigh */
    COLONY_WIRE_CAN_FD = 1, /* CAN FD: one 16-byte SensorReport frame */
    COLONY_WIRE_SERIAL = 2  /* COBS + CRC-16 frames on a byte stream */
} colony_wire_t;

/* What the robot team implements. Every function gets `context` back; none may block for long. */
typedef struct {
    void *context;
    /* A free-running millisecond clock; it may wrap at 2^32. */
    uint32_t (*now_ms)(void *context);
    /* The 7 ranges as wire codes: 0..COLONY_RANGE_MAX_MM mm, or COLONY_RANGE_BLOCKED (covered,
     * saturated, failed) or COLONY_RANGE_NO_ECHO (nothing in range). Sensor 0 looks right-forward. */
    void (*read_ranges)(void *context, uint16_t codes[COLONY_FW_RANGE_COUNT]);
    /* COLONY_SENSOR_STATUS_BUMPER and _STALE as the sensors say now; other bits are ignored. */
    uint8_t (*read_sensor_status)(void *context);
    /* Apply wheel speeds, mm/s, forward positive; (0, 0) brakes. */
    void (*set_wheels)(void *context, int16_t left_mm_s, int16_t right_mm_s);
    /* Net wheel travel since power-up, mm (left, right), forward positive. */
    void (*read_odometry)(void *context, int32_t travel_mm[2]);
    /* COLONY_HEALTH_FLAGS_MOTOR_FAULT, _SENSOR_FAULT, _LOW_BATTERY as the hardware says now, and
     * _BUS_ERROR if the CAN controller went error-passive or bus-off since the last call. */
    uint8_t (*read_health)(void *context);
    /* 16 bits of entropy for the boot id (an ADC's noise, a unique id hashed with a counter). */
    uint16_t (*random16)(void *context);
    /* Queue one CAN frame (11-bit id; fd: a CAN FD frame with bit-rate switch); 0 when queued. */
    int (*send_can)(void *context, uint16_t id, const uint8_t *data, uint8_t length, int fd);
    /* Queue bytes on the serial line; 0 when queued. */
    int (*send_serial)(void *context, const uint8_t *bytes, size_t length);
} colony_hal_t;

typedef struct {
    uint8_t robot_id;          /* 1..COLONY_MAX_ROBOT_ID */
    colony_wire_t wire;
    uint16_t watchdog_ms;      /* > 0; default 100 */
    uint16_t heartbeat_ms;     /* > 0; default 100 */
    uint16_t odometry_every;   /* an odometry after every this many commands; > 0, default 1 */
    uint8_t protocol_version;  /* what heartbeats claim: COLONY_PROTOCOL_VERSION unless emulating */
    uint16_t schema_hash;      /* likewise COLONY_SCHEMA_HASH */
} colony_fw_config_t;

/* Counters of what the firmware received and refused, for a robot's own diagnostics. */
typedef struct {
    uint32_t frames;        /* CAN frames or serial frames addressed to this robot or to all */
    uint32_t dropped;       /* of those, refused: bad length, CRC-16 or CRC-8, version, field values */
    uint32_t send_failures; /* HAL send calls that returned non-zero */
} colony_fw_counters_t;

typedef struct {
    colony_hal_t hal;
    colony_fw_config_t config;
    colony_fw_counters_t counters;
    uint8_t booted;
    uint8_t state;              /* enum colony_robot_state */
    uint8_t watchdog_tripped;   /* latched until CLEAR_FAULTS */
    uint8_t bus_error;          /* BUS_ERROR seen since the last heartbeat */
    uint8_t hardware;           /* the last read_health */
    uint16_t boot_id;
    uint16_t boots;
    uint16_t last_command_seq;
    uint32_t commands_received; /* since boot, obeyed or not */
    int16_t speed_mm_s[2];      /* applied now */
    int32_t travel_at_boot[2];
    uint32_t last_obeyed_ms;
    uint32_t next_heartbeat_ms;
    uint16_t frame_seq;         /* serial frame counter */
    uint8_t rx[COLONY_MAX_FRAME];
    uint8_t rx_length;
    uint8_t rx_overflow;
} colony_firmware_t;

/* Fill `config` with the defaults for robot `robot_id` on `wire`. */
void colony_fw_default_config(colony_fw_config_t *config, uint8_t robot_id, colony_wire_t wire);
/* COLONY_OK, or COLONY_ERR_INVALID for a robot id, wire, timing or missing HAL function that is wrong. */
int colony_fw_init(colony_firmware_t *fw, const colony_hal_t *hal, const colony_fw_config_t *config);
/* Power-up or reset: new boot id, odometry from here, wheels off, BOOT heartbeat, latched. */
void colony_fw_boot(colony_firmware_t *fw);
/* Watchdog, heartbeats and health at the HAL's now; call at least every millisecond or two. */
void colony_fw_poll(colony_firmware_t *fw);
/* One received CAN frame (any identifier: only this robot's commands and the emergency stop act). */
void colony_fw_on_can(colony_firmware_t *fw, uint16_t id, const uint8_t *data, uint8_t length, int fd);
/* Received serial bytes, in any chunking; frames to other robots are ignored. */
void colony_fw_on_serial(colony_firmware_t *fw, const uint8_t *bytes, size_t length);
/* Milliseconds from the HAL's now until colony_fw_poll next has something to do (0: now). */
uint32_t colony_fw_ms_until_event(const colony_firmware_t *fw);
/* The health bits a heartbeat would carry now. */
uint8_t colony_fw_errors(const colony_firmware_t *fw);

#ifdef __cplusplus
}
#endif

#endif /* COLONY_FIRMWARE_H */
