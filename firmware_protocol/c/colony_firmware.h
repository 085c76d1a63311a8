/* The colony robot's firmware: the protocol's state machine, in portable C99.
 *
 * No heap, no floating point, no division, fixed-size buffers; everything it touches is in one
 * colony_firmware_t the caller owns. The robot team fills in a colony_hal_t (a clock in ms,
 * the 7 range sensors, the two wheels, odometry, health, a unique id, and a way to send a CAN
 * frame or serial bytes; optionally a hardware watchdog and a stop input) and calls:
 *
 *     colony_fw_init(&fw, &hal, &config);   once (refuses a wrong configuration)
 *     colony_fw_boot(&fw);                   at power-up (hello: Heartbeat, Status, Identity, counters)
 *     colony_fw_can_isr(&fw, ...)            in the CAN receive interrupt, before any queue:
 *                                            an emergency stop brakes and latches there
 *     colony_fw_serial_isr(&fw, bytes, n)    likewise in the UART receive interrupt
 *     colony_fw_on_can(&fw, ...)             from the main loop, for every other CAN frame, or
 *     colony_fw_on_serial(&fw, bytes, n)     for every chunk of serial bytes received
 *     colony_fw_poll(&fw);                   after the queued frames, every ms or two: stops, health,
 *                                            stop input, watchdog, ramp, heartbeats; kicks the
 *                                            hardware watchdog when it finished within budget
 *
 * The rules, numbered as in the design of issue 23, are those of the Python mock firmware
 * (firmware_protocol/mock/firmware.py has the same list; docs/bridge.md explains them), and the
 * mock colony runs this code in its place; a test feeds both the same frames and compares:
 *
 * - Boot: new boot id and session, odometry from zero, wheels off, latched (BOOT); the hello is
 *   Heartbeat (state BOOT), Status, Identity, ReceiveCounters, SafetyCounters.
 * - 1 Emergency stop: CAN id 0 any length; serial kind 0 to robot 0 or this robot whose CRC-16
 *   checks, any version and length. It latches (EMERGENCY_STOP); unknown_stops when the payload
 *   is not one byte of a StopReason. Heartbeat, Status, Identity at every stop. The interrupt
 *   entry points brake at once; the bookkeeping follows in the stream's order (see below).
 * - Latched (STOPPED or FAULT): wheels at zero. The session goes up by one at every latch from a
 *   released state, so no frame sent before it can release.
 * - 2 Command: taken only if its seq is newer than the newest taken (stale ones are counted,
 *   not answered); every command taken is answered by a sensor report of its seq (two halves on
 *   classic CAN), obeyed or not, and every odometry_every-th by an odometry. Clamped to
 *   max_speed_mm_s (speed_clamps).
 * - 3 Ramp: ramp_mm_s_per_ms times the ms since the last ramp update (at most watchdog_ms); an
 *   update is an obeyed command, a poll's step, or a brake, an accepted Release included.
 *   Braking to zero (stop, latch, fault, watchdog, no ENABLE) is immediate.
 * - 4 Release: acts only while latched, with the current boot id and session and the stop input
 *   inactive (a FAULT stays while MOTOR_FAULT does; WATCHDOG_TRIPPED is cleared either way).
 *   Wrong boot id or session: stale_releases. Every Release that checks out gets a Status.
 * - 5 Watchdog: RUNNING with no obeyed command for watchdog_ms brakes and latches (WATCHDOG).
 *   The hardware watchdog is kicked at the end of a poll that took at most poll_budget_ms.
 * - 6 Motor fault latches in FAULT. 7 Stop input: read at every poll, command and release,
 *   after the health; it latches (STOP_INPUT), and a heartbeat goes out only when that changes.
 * - 8 Authentication: a frame is decoded first (length, then CRC-8); then SecureCommand and
 *   SecureRelease count only with a freshness above the last and a MAC that checks (an all-zero
 *   auth_key is no key: none checks), and with require_auth a plain Command or Release is
 *   ignored. Each refusal: unauthenticated.
 * - 9 Status and Identity with every heartbeat while latched; Status, Identity and both counters
 *   with every status_every-th heartbeat (all heartbeats count, the hello's and the latches').
 *
 * What it counts: each frame once, by the first check it fails. frames: CAN id 0 and this
 * robot's Command/Release/SecureCommand/SecureRelease ids; serial: every frame that fails COBS,
 * its minimum length or its CRC-16 (its address unknown: every robot on a shared line counts
 * it), stops, and this robot's host-kind frames. length_failures: lengths, framing, another
 * protocol version, a 16-byte kind on classic CAN, field values; crc_failures: CRC-8, CRC-16.
 * overruns: serial frames longer than COLONY_MAX_FRAME (not counted in frames: never received
 * whole) and what the HAL's queue dropped (colony_fw_note_overrun).
 *
 * Interrupts and order: colony_fw_can_isr / colony_fw_serial_isr brake for a stop before any
 * queue, then the main loop hands the queued frames to on_can / on_serial and calls poll. Frames
 * queued before the stop are older than it and are handled first (the wheels stay braked), then
 * poll latches; on serial the main path latches when it meets the stop frame in the stream. So
 * a Release that preceded a stop on the wire cannot undo it.
 *
 * Reply-time budget: colony_fw_on_can / colony_fw_on_serial hand a command's replies to the
 * HAL's send function before they return, after a fixed amount of work (no loop depends on
 * anything but the frame's fixed size); see docs/bridge.md for the budget and its measurement.
 */

#ifndef COLONY_FIRMWARE_H
#define COLONY_FIRMWARE_H

#include <stddef.h>
#include <stdint.h>

#include "colony_auth.h"
#include "colony_protocol.h"

#ifdef __cplusplus
extern "C" {
#endif

#define COLONY_FW_RANGE_COUNT 7u
#define COLONY_FW_DEFAULT_WATCHDOG_MS 100u
#define COLONY_FW_DEFAULT_HEARTBEAT_MS 100u
#define COLONY_FW_DEFAULT_MAX_SPEED_MM_S 300u
#define COLONY_FW_DEFAULT_RAMP_MM_S_PER_MS 20u
#define COLONY_FW_DEFAULT_STATUS_EVERY 10u
#define COLONY_FW_DEFAULT_POLL_BUDGET_MS 5u
#define COLONY_FW_MAX_BUILD_ID 0xFFFFFFu
/* Health bits the hardware reports through read_health (WATCHDOG_TRIPPED is the firmware's own). */
#define COLONY_FW_HARDWARE_HEALTH (COLONY_HEALTH_FLAGS_MOTOR_FAULT | COLONY_HEALTH_FLAGS_SENSOR_FAULT | \
                                   COLONY_HEALTH_FLAGS_LOW_BATTERY | COLONY_HEALTH_FLAGS_BUS_ERROR)
/* Sensor status bits the hardware reports through read_sensor_status. */
#define COLONY_FW_HARDWARE_STATUS (COLONY_SENSOR_STATUS_BUMPER | COLONY_SENSOR_STATUS_STALE)

/* Why the robot is latched (the wire's LatchReason). */
enum colony_latch_reason {
    COLONY_LATCH_NONE = 0,
    COLONY_LATCH_BOOT = 1,
    COLONY_LATCH_EMERGENCY_STOP = 2,
    COLONY_LATCH_HOST_STOP = 3,
    COLONY_LATCH_WATCHDOG = 4,
    COLONY_LATCH_MOTOR_FAULT = 5,
    COLONY_LATCH_STOP_INPUT = 6
};

typedef enum {
    COLONY_WIRE_CAN = 0,    /* classic CAN: a sensor report goes out as SensorLow + SensorHigh */
    COLONY_WIRE_CAN_FD = 1, /* CAN FD: one 16-byte SensorReport frame */
    COLONY_WIRE_SERIAL = 2  /* COBS + CRC-16 frames on a byte stream */
} colony_wire_t;

/* What the robot team implements. Every function gets `context` back; none may block for long
 * (a poll that takes longer than poll_budget_ms does not kick the hardware watchdog). */
typedef struct {
    void *context;
    /* A free-running millisecond clock; it may wrap at 2^32. */
    uint32_t (*now_ms)(void *context);
    /* The 7 ranges as wire codes: 0..COLONY_RANGE_MAX_MM mm, or COLONY_RANGE_BLOCKED (covered,
     * saturated, failed) or COLONY_RANGE_NO_ECHO (nothing in range). Sensor 0 looks right-forward. */
    void (*read_ranges)(void *context, uint16_t codes[COLONY_FW_RANGE_COUNT]);
    /* COLONY_SENSOR_STATUS_BUMPER and _STALE as the sensors say now; other bits are ignored. */
    uint8_t (*read_sensor_status)(void *context);
    /* Apply wheel speeds, mm/s, forward positive; (0, 0) brakes. Also called from the receive
     * interrupt (colony_fw_stop_from_isr) with (0, 0): it must be safe there. */
    void (*set_wheels)(void *context, int16_t left_mm_s, int16_t right_mm_s);
    /* Net wheel travel since power-up, mm (left, right), forward positive. */
    void (*read_odometry)(void *context, int32_t travel_mm[2]);
    /* COLONY_HEALTH_FLAGS_MOTOR_FAULT, _SENSOR_FAULT, _LOW_BATTERY as the hardware says now, and
     * _BUS_ERROR if the CAN controller went error-passive or bus-off since the last call. */
    uint8_t (*read_health)(void *context);
    /* 16 bits of entropy for the boot id and session (an ADC's noise, a unique id hashed with a counter). */
    uint16_t (*random16)(void *context);
    /* This board's 32-bit unique id (e.g. the MCU's UID register hashed), sent in Identity. */
    uint32_t (*unique_id)(void *context);
    /* Queue one CAN frame (11-bit id; fd: a CAN FD frame with bit-rate switch); 0 when queued. */
    int (*send_can)(void *context, uint16_t id, const uint8_t *data, uint8_t length, int fd);
    /* Queue bytes on the serial line; 0 when queued. */
    int (*send_serial)(void *context, const uint8_t *bytes, size_t length);
    /* Optional (NULL: none). Reload the hardware watchdog; called at the end of a poll that took
     * at most poll_budget_ms, so a HAL call that hangs lets the hardware reset the MCU. */
    void (*kick_watchdog)(void *context);
    /* Optional (NULL: none). Non-zero while a hardware stop input (a button, a safety relay's
     * contact) is active: the robot latches (STOP_INPUT) and refuses a Release meanwhile. */
    int (*read_stop_input)(void *context);
} colony_hal_t;

typedef struct {
    uint8_t robot_id;          /* 1..COLONY_MAX_ROBOT_ID */
    colony_wire_t wire;
    uint16_t watchdog_ms;      /* > 0; default 100 */
    uint16_t heartbeat_ms;     /* > 0; default 100 */
    uint16_t odometry_every;   /* an odometry after every this many commands; > 0, default 1 */
    uint8_t protocol_version;  /* what heartbeats claim: COLONY_PROTOCOL_VERSION unless emulating */
    uint16_t schema_hash;      /* likewise COLONY_SCHEMA_HASH */
    uint16_t max_speed_mm_s;   /* every wheel speed is clamped to +-this; 1..32767, default 300 */
    uint16_t ramp_mm_s_per_ms; /* a wheel's speed changes by at most this per ms; > 0, default 20 */
    uint16_t status_every;     /* counters (and Status, Identity while released) every this many heartbeats; > 0, default 10 */
    uint16_t poll_budget_ms;   /* a poll that takes longer does not kick the hardware watchdog; default 5 */
    uint32_t build_id;         /* sent in Identity; 0..COLONY_FW_MAX_BUILD_ID */
    uint8_t auth_key[COLONY_AUTH_KEY_BYTES]; /* the key of SecureCommand/SecureRelease MACs; all zeros: no key */
    uint8_t require_auth;      /* non-zero: only authenticated commands and releases count (not on classic CAN) */
} colony_fw_config_t;

/* What the firmware counted since boot (the wire carries them modulo their field's width). */
typedef struct {
    uint32_t frames;          /* CAN or serial frames addressed to this robot or to all, valid or not */
    uint32_t crc_failures;    /* of those, refused for a CRC-8 or CRC-16 mismatch */
    uint32_t length_failures; /* refused for a length, framing, version or field value */
    uint32_t overruns;        /* frames lost: overlong serial frames and what the HAL reported */
    uint32_t speed_clamps;    /* commands with a wheel cut to max_speed_mm_s */
    uint32_t ramp_clamps;     /* commands whose target the ramp could not reach at once */
    uint32_t stale_commands;  /* commands not newer than the newest taken */
    uint32_t stale_releases;  /* releases with another boot id or session */
    uint32_t unauthenticated; /* commands and releases refused by the authentication rules */
    uint32_t unknown_stops;   /* emergency stops with an unknown reason or a wrong length */
    uint32_t watchdog_trips;
    uint32_t bus_off_count;   /* CAN bus-off recoveries the HAL reported */
    uint32_t send_failures;   /* HAL send calls that returned non-zero */
} colony_fw_counters_t;

/* Written only by the interrupt entry points (single writer; 32-bit reads are atomic on a Cortex-M). */
typedef struct {
    uint32_t stops;           /* stops latched in an interrupt */
    uint32_t stop_frames;     /* of those, stop frames (counted in frames) */
    uint32_t unknown_stops;
    uint32_t overruns;        /* colony_fw_note_overrun */
    uint32_t bus_offs;        /* colony_fw_note_bus_off */
    uint8_t serial_used;      /* colony_fw_serial_isr sees the stream: it alone takes stop frames */
    uint8_t rx_length;
    uint8_t rx_overflow;
    uint8_t rx[COLONY_MAX_FRAME];
} colony_fw_isr_t;

typedef struct {
    colony_hal_t hal;
    colony_fw_config_t config;
    colony_fw_counters_t counters;
    volatile colony_fw_isr_t isr;
    uint32_t isr_stops_taken;   /* isr.stops whose bookkeeping is done */
    uint8_t booted;
    uint8_t state;              /* enum colony_robot_state */
    uint8_t latch_reason;       /* enum colony_latch_reason */
    uint8_t watchdog_tripped;   /* until an accepted Release */
    uint8_t bus_error;          /* BUS_ERROR seen since the last heartbeat */
    uint8_t hardware;           /* the last read_health */
    uint8_t has_seq;            /* newest_seq holds a command's seq */
    uint8_t has_key;            /* config.auth_key is not all zeros */
    uint16_t boot_id;
    uint16_t session;
    uint16_t boots;
    uint16_t newest_seq;        /* the newest command taken: what heartbeats report */
    uint16_t odometry_countdown;
    uint16_t status_countdown;
    uint32_t last_freshness;    /* of the newest authenticated frame taken in this boot */
    uint32_t commands_received; /* commands taken since boot, obeyed or not */
    int16_t speed_mm_s[2];      /* applied now */
    int16_t target_mm_s[2];     /* what the ramp moves toward */
    int32_t travel_at_boot[2];
    uint32_t last_obeyed_ms;
    uint32_t last_ramp_ms;
    uint32_t next_heartbeat_ms;
    uint16_t frame_seq;         /* serial frame counter */
    uint8_t rx[COLONY_MAX_FRAME];
    uint8_t rx_length;
    uint8_t rx_overflow;
} colony_firmware_t;

/* Fill `config` with the defaults for robot `robot_id` on `wire`. */
void colony_fw_default_config(colony_fw_config_t *config, uint8_t robot_id, colony_wire_t wire);
/* COLONY_OK, or COLONY_ERR_INVALID for a robot id, wire, timing, limit or missing HAL function
 * that is wrong, and for require_auth on classic CAN (secure frames need 16 bytes) or without a key. */
int colony_fw_init(colony_firmware_t *fw, const colony_hal_t *hal, const colony_fw_config_t *config);
/* Power-up or reset: new boot id and session, odometry from here, wheels off, latched (BOOT). */
void colony_fw_boot(colony_firmware_t *fw);
/* Stops from interrupts, health, stop input, watchdog, ramp and heartbeats at the HAL's now; then
 * the hardware watchdog's kick if the poll took at most poll_budget_ms. Call every ms or two. */
void colony_fw_poll(colony_firmware_t *fw);
/* The bookkeeping of stops the interrupt entry points latched (latch reason, session, Heartbeat
 * and Status); poll does it first. A main loop calls it (or poll) after it has handed the frames
 * queued before the stop to on_can/on_serial, never before: those frames are older than the stop
 * (a Release among them must not undo it). Until then the wheels stay braked. */
void colony_fw_service(colony_firmware_t *fw);
/* One received CAN frame (any identifier: only this robot's frames and the emergency stop act). */
void colony_fw_on_can(colony_firmware_t *fw, uint16_t id, const uint8_t *data, uint8_t length, int fd);
/* Received serial bytes, in any chunking; frames to other robots are ignored. */
void colony_fw_on_serial(colony_firmware_t *fw, const uint8_t *bytes, size_t length);

/* Interrupt-safe entry points. They touch only fw->isr and hal.set_wheels(0, 0). */
/* Brake at once; the next poll (or colony_fw_service) latches (EMERGENCY_STOP) and tells the host. */
void colony_fw_stop_from_isr(colony_firmware_t *fw);
/* For every received CAN frame, before it is queued: 1 if it was an emergency stop (braked and
 * latched: it need not be queued), else 0 (queue it for colony_fw_on_can). */
int colony_fw_can_isr(colony_firmware_t *fw, uint16_t id, const uint8_t *data, uint8_t length);
/* For every received serial chunk, before it is queued: finds stop frames in the stream and
 * brakes (the main path, meeting each stop frame later, latches there, in the stream's order,
 * without counting it again). */
void colony_fw_serial_isr(colony_firmware_t *fw, const uint8_t *bytes, size_t length);
/* The HAL's receive queue dropped `frames` frames. */
void colony_fw_note_overrun(colony_firmware_t *fw, uint32_t frames);
/* The HAL recovered the CAN controller from bus-off. */
void colony_fw_note_bus_off(colony_firmware_t *fw);

/* Milliseconds from the HAL's now until colony_fw_poll next has something to do (0: now). */
uint32_t colony_fw_ms_until_event(const colony_firmware_t *fw);
/* The health bits a heartbeat would carry now. */
uint8_t colony_fw_errors(const colony_firmware_t *fw);
/* The counters now, the interrupt entry points' included. */
void colony_fw_counters(const colony_firmware_t *fw, colony_fw_counters_t *out);
/* 1 while latched (STOPPED or FAULT). */
uint8_t colony_fw_latched(const colony_firmware_t *fw);

#ifdef __cplusplus
}
#endif

#endif /* COLONY_FIRMWARE_H */
