/* A worked example of the hardware layer colony_firmware.c runs on: a Cortex-M robot on CAN.
 *
 * The robot of this example has a 1 kHz SysTick, seven time-of-flight range sensors, two motor
 * drivers with a fault pin, wheel encoders, a battery voltage divider, a bumper switch, a stop
 * button wired to an input pin, an independent watchdog (IWDG-style: once started, only a reload
 * keeps the MCU from resetting) and a CAN controller with two receive FIFOs. The board_*
 * functions are its board support package: each is declared here and given a weak placeholder
 * body, so this file builds and links on its own (the Cortex-M build check in the tests does
 * exactly that); a robot team replaces them with its drivers. Everything colony-specific is in
 * the interrupt handlers, the colony_hal_t functions below and main().
 *
 * What it shows:
 * - Acceptance filters: filter 0 passes identifier 0x000 alone into FIFO 0, filter 1 the robot's
 *   own host-to-robot identifiers (Command, Release) into FIFO 1. A stop never waits behind
 *   commands in hardware, and the FIFO 0 interrupt hands it to colony_fw_can_isr, which brakes
 *   and latches at once; only other frames go to the ring, which reports what it drops
 *   (colony_fw_note_overrun).
 * - The hardware watchdog is reloaded only through the HAL's kick_watchdog, which the firmware
 *   calls at the end of a poll that took at most poll_budget_ms: a HAL call that hangs (an I2C
 *   bus locked up) lets the watchdog reset the MCU, and boot leaves the wheels stopped.
 * - Bus-off recovery: the controller waits 128 occurrences of 11 recessive bits, then the main
 *   loop re-enables it and counts it (colony_fw_note_bus_off, reported in Status).
 * - The unique id: the MCU's 96-bit UID register hashed (FNV-1a) to 32 bits.
 * - The stop button: its edge interrupt brakes at once (colony_fw_stop_from_isr), and while it is
 *   held read_stop_input keeps the robot latched.
 *
 * Build (see docs/bridge.md):
 *   arm-none-eabi-gcc -std=c99 -mcpu=cortex-m0plus -mthumb -Os -Wall -Wextra -Werror \
 *       -ffunction-sections -fdata-sections -Wl,--gc-sections --specs=nano.specs --specs=nosys.specs \
 *       colony_hal_example.c colony_firmware.c colony_auth.c colony_protocol.c -o robot.elf
 */

#include "colony_firmware.h"

#include <stddef.h>
#include <stdint.h>

#define ROBOT_ID 3u                /* from DIP switches or flash, in a real robot */
#define BUILD_ID 0x000301u         /* stamped by the build */
#define MM_PER_TICK_Q16 5148       /* 65536 / 12.73 ticks per mm: no division at run time */
#define LOW_BATTERY_MV 6400u       /* a 2S lithium pack near empty */
#define RX_QUEUE 16u               /* CAN frames buffered between the interrupt and the main loop; a power of 2 */
#define WATCHDOG_TIMEOUT_MS 50u    /* the IWDG's reload period: ten poll budgets */
#define BUS_OFF_WAIT_MS 3u         /* 128 x 11 recessive bits at 500 kbit/s = 2.8 ms */
#define UID_WORDS 3u               /* the UID register's 96 bits */

#if defined(__GNUC__)
#define WEAK __attribute__((weak))
#else
#define WEAK
#endif

/* --- the board support package (placeholders; a robot team links its own) ------------------ */

WEAK int32_t board_tof_read_mm(unsigned sensor);      /* distance in mm, -1 no target, -2 failed */
WEAK void board_motor_set(unsigned side, int32_t mm_s);  /* closed-loop wheel speed, 0 brakes; safe in an interrupt */
WEAK int board_motor_fault(void);                     /* a driver's fault pin (over-current, stall) */
WEAK int32_t board_encoder_ticks(unsigned side);      /* signed, since power-up */
WEAK uint32_t board_battery_mv(void);
WEAK int board_bumper_pressed(void);
WEAK int board_stop_input_active(void);               /* the stop button's pin, debounced */
WEAK int board_can_send(uint16_t id, const uint8_t *data, uint8_t length); /* 0: queued in a mailbox */
WEAK int board_can_take_error(void);                  /* error-passive or bus-off since the last call */
WEAK int board_can_bus_off(void);                     /* the controller is bus-off now */
WEAK void board_can_restart(void);                    /* leave bus-off: re-enable the controller */
WEAK void board_can_filter(unsigned bank, uint16_t id, uint16_t mask, unsigned fifo);
WEAK uint32_t board_uid_word(unsigned index);         /* the MCU's unique id register, 32 bits at a time */
WEAK void board_watchdog_start(uint32_t timeout_ms);  /* IWDG: start it (it cannot be stopped) */
WEAK void board_watchdog_reload(void);
WEAK uint16_t board_entropy16(void);                  /* e.g. the low bits of a floating ADC input */
WEAK void board_init(void);
WEAK void board_wait_for_interrupt(void);

WEAK int32_t board_tof_read_mm(unsigned sensor) { (void)sensor; return -1; }
WEAK void board_motor_set(unsigned side, int32_t mm_s) { (void)side; (void)mm_s; }
WEAK int board_motor_fault(void) { return 0; }
WEAK int32_t board_encoder_ticks(unsigned side) { (void)side; return 0; }
WEAK uint32_t board_battery_mv(void) { return 7400u; }
WEAK int board_bumper_pressed(void) { return 0; }
WEAK int board_stop_input_active(void) { return 0; }
WEAK int board_can_send(uint16_t id, const uint8_t *data, uint8_t length) { (void)id; (void)data; (void)length; return 0; }
WEAK int board_can_take_error(void) { return 0; }
WEAK int board_can_bus_off(void) { return 0; }
WEAK void board_can_restart(void) {}
WEAK void board_can_filter(unsigned bank, uint16_t id, uint16_t mask, unsigned fifo) { (void)bank; (void)id; (void)mask; (void)fifo; }
WEAK uint32_t board_uid_word(unsigned index) { return 0x12345678u + index; }
WEAK void board_watchdog_start(uint32_t timeout_ms) { (void)timeout_ms; }
WEAK void board_watchdog_reload(void) {}
WEAK uint16_t board_entropy16(void) { return 0x5EEDu; }
WEAK void board_init(void) {}
WEAK void board_wait_for_interrupt(void) {}

/* --- interrupts ---------------------------------------------------------------------------- */

static colony_firmware_t firmware;
static volatile uint32_t milliseconds;

typedef struct {
    uint16_t id;
    uint8_t length;
    uint8_t data[8];
} rx_frame_t;

static volatile rx_frame_t rx_queue[RX_QUEUE];
static volatile uint8_t rx_head;
static volatile uint8_t rx_tail;

void SysTick_Handler(void);
void SysTick_Handler(void)
{
    ++milliseconds;
}

/* Called by the CAN driver's receive interrupts (both FIFOs) for every frame that passed the
 * acceptance filters. The stop is taken here, before the ring that could be full. */
void board_can_received(uint16_t id, const uint8_t *data, uint8_t length);
void board_can_received(uint16_t id, const uint8_t *data, uint8_t length)
{
    uint8_t next = (uint8_t)((rx_head + 1u) & (RX_QUEUE - 1u));
    unsigned i;
    if (colony_fw_can_isr(&firmware, id, data, length)) {
        return;
    }
    if (next == rx_tail || length > 8u) {
        colony_fw_note_overrun(&firmware, 1u); /* lost: the host counts its report missing, the robot its overrun */
        return;
    }
    rx_queue[rx_head].id = id;
    rx_queue[rx_head].length = length;
    for (i = 0u; i < length; ++i) {
        rx_queue[rx_head].data[i] = data[i];
    }
    rx_head = next;
}

/* The stop button's falling edge. */
void board_stop_input_edge(void);
void board_stop_input_edge(void)
{
    colony_fw_stop_from_isr(&firmware);
}

/* --- the colony hardware layer ------------------------------------------------------------- */

static uint32_t hal_now_ms(void *context)
{
    (void)context;
    return milliseconds; /* one aligned 32-bit read: atomic on a Cortex-M */
}

static void hal_read_ranges(void *context, uint16_t codes[COLONY_FW_RANGE_COUNT])
{
    unsigned i;
    (void)context;
    for (i = 0u; i < COLONY_FW_RANGE_COUNT; ++i) {
        int32_t mm = board_tof_read_mm(i);
        if (mm == -1 || mm > (int32_t)COLONY_RANGE_MAX_MM) {
            codes[i] = COLONY_RANGE_NO_ECHO;
        } else if (mm < 0) {
            codes[i] = COLONY_RANGE_BLOCKED;
        } else {
            codes[i] = (uint16_t)mm;
        }
    }
}

static uint8_t hal_read_sensor_status(void *context)
{
    (void)context;
    return board_bumper_pressed() ? COLONY_SENSOR_STATUS_BUMPER : 0u;
}

static void hal_set_wheels(void *context, int16_t left_mm_s, int16_t right_mm_s)
{
    (void)context;
    board_motor_set(0u, left_mm_s);
    board_motor_set(1u, right_mm_s);
}

static int32_t ticks_to_mm(int32_t ticks)
{
    int64_t magnitude = (int64_t)(ticks < 0 ? -(int64_t)ticks : (int64_t)ticks) * MM_PER_TICK_Q16;
    int32_t mm = (int32_t)(magnitude >> 16);
    return ticks < 0 ? -mm : mm;
}

static void hal_read_odometry(void *context, int32_t travel_mm[2])
{
    (void)context;
    travel_mm[0] = ticks_to_mm(board_encoder_ticks(0u));
    travel_mm[1] = ticks_to_mm(board_encoder_ticks(1u));
}

static uint8_t hal_read_health(void *context)
{
    unsigned health = 0u;
    unsigned i;
    (void)context;
    if (board_motor_fault()) {
        health |= COLONY_HEALTH_FLAGS_MOTOR_FAULT;
    }
    for (i = 0u; i < COLONY_FW_RANGE_COUNT; ++i) {
        if (board_tof_read_mm(i) == -2) {
            health |= COLONY_HEALTH_FLAGS_SENSOR_FAULT;
        }
    }
    if (board_battery_mv() < LOW_BATTERY_MV) {
        health |= COLONY_HEALTH_FLAGS_LOW_BATTERY;
    }
    if (board_can_take_error()) {
        health |= COLONY_HEALTH_FLAGS_BUS_ERROR;
    }
    return (uint8_t)health;
}

static uint16_t hal_random16(void *context)
{
    (void)context;
    return (uint16_t)(board_entropy16() ^ (uint16_t)milliseconds);
}

/* FNV-1a over the UID register's bytes: 32 bits that differ between boards. */
static uint32_t hal_unique_id(void *context)
{
    uint32_t hash = 0x811C9DC5u;
    unsigned word, byte;
    (void)context;
    for (word = 0u; word < UID_WORDS; ++word) {
        uint32_t value = board_uid_word(word);
        for (byte = 0u; byte < 4u; ++byte) {
            hash = (hash ^ ((value >> (8u * byte)) & 0xFFu)) * 0x01000193u;
        }
    }
    return hash;
}

static void hal_kick_watchdog(void *context)
{
    (void)context;
    board_watchdog_reload();
}

static int hal_read_stop_input(void *context)
{
    (void)context;
    return board_stop_input_active();
}

static int hal_send_can(void *context, uint16_t id, const uint8_t *data, uint8_t length, int fd)
{
    (void)context;
    (void)fd; /* a classic CAN controller: the firmware is configured COLONY_WIRE_CAN, never asks for FD */
    return board_can_send(id, data, length);
}

static int hal_send_serial(void *context, const uint8_t *bytes, size_t length)
{
    (void)context;
    (void)bytes;
    (void)length;
    return -1; /* this robot is on CAN */
}

/* After bus-off the controller must see 128 x 11 recessive bits before it may send again. */
static void recover_bus_off(uint32_t now, uint32_t *bus_off_since, uint8_t *bus_off)
{
    if (!board_can_bus_off()) {
        *bus_off = 0u;
        return;
    }
    if (!*bus_off) {
        *bus_off = 1u;
        *bus_off_since = now;
    } else if (now - *bus_off_since >= BUS_OFF_WAIT_MS) {
        board_can_restart();
        colony_fw_note_bus_off(&firmware);
        *bus_off = 0u;
    }
}

int main(void)
{
    static colony_hal_t hal; /* static: copied by init, kept off the stack */
    static colony_fw_config_t config;
    uint32_t bus_off_since = 0u;
    uint8_t bus_off = 0u;
    hal.context = NULL;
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
    board_init();
    board_can_filter(0u, COLONY_CAN_ID(COLONY_KIND_EMERGENCY_STOP, COLONY_BROADCAST_ID), 0x7FFu, 0u);
    /* Command (kind 1) and Release (kind 7) differ in kind bits 1 and 2: one mask passes both,
     * with kinds 3 and 5 (robot-to-host, never sent by the host), which the firmware ignores. */
    board_can_filter(1u, COLONY_CAN_ID(COLONY_KIND_COMMAND, ROBOT_ID), 0x7FFu & ~(0x6u << COLONY_ROBOT_ID_BITS), 1u);
    colony_fw_default_config(&config, ROBOT_ID, COLONY_WIRE_CAN);
    config.build_id = BUILD_ID;
    if (colony_fw_init(&firmware, &hal, &config) != COLONY_OK) {
        for (;;) {
            board_wait_for_interrupt(); /* a wrong configuration: never drive */
        }
    }
    colony_fw_boot(&firmware);
    board_watchdog_start(WATCHDOG_TIMEOUT_MS);
    for (;;) {
        while (rx_tail != rx_head) {
            rx_frame_t frame;
            unsigned i;
            frame.id = rx_queue[rx_tail].id;
            frame.length = rx_queue[rx_tail].length;
            for (i = 0u; i < frame.length; ++i) {
                frame.data[i] = rx_queue[rx_tail].data[i];
            }
            rx_tail = (uint8_t)((rx_tail + 1u) & (RX_QUEUE - 1u));
            colony_fw_on_can(&firmware, frame.id, frame.data, frame.length, 0);
        }
        recover_bus_off(milliseconds, &bus_off_since, &bus_off);
        colony_fw_poll(&firmware);
        board_wait_for_interrupt(); /* SysTick or a CAN frame wakes the loop within 1 ms */
    }
}
