/* A worked example of the hardware layer colony_firmware.c runs on: a Cortex-M robot on CAN.
 *
 * The robot of this example has a 1 kHz SysTick, seven time-of-flight range sensors, two motor
 * drivers with a fault pin, wheel encoders, a battery voltage divider, a bumper switch and a CAN
 * controller. The board_* functions are its board support package: each is declared here and
 * given a weak placeholder body, so this file builds and links on its own (the Cortex-M build
 * check in the tests does exactly that); a robot team replaces them with its drivers. Everything
 * colony-specific is in the colony_hal_t functions below and in main().
 *
 * Build (see docs/bridge.md):
 *   arm-none-eabi-gcc -std=c99 -mcpu=cortex-m0plus -mthumb -Os -Wall -Wextra -Werror \
 *       -ffunction-sections -fdata-sections -Wl,--gc-sections --specs=nano.specs --specs=nosys.specs \
 *       colony_hal_example.c colony_firmware.c colony_protocol.c -o robot.elf
 */

#include "colony_firmware.h"

#include <stddef.h>
#include <stdint.h>

#define ROBOT_ID 3u                     /* from DIP switches or flash, in a real robot */
#define ENCODER_TICKS_PER_MM_X100 1273  /* 12.73 ticks per mm, in hundredths: no floating point */
#define LOW_BATTERY_MV 6400u            /* a 2S lithium pack near empty */
#define RX_QUEUE 16u                    /* CAN frames buffered between the interrupt and the main loop */

#if defined(__GNUC__)
#define WEAK __attribute__((weak))
#else
#define WEAK
#endif

/* --- the board support package (placeholders; a robot team links its own) ------------------ */

WEAK int32_t board_tof_read_mm(unsigned sensor);      /* distance in mm, -1 no target, -2 failed */
WEAK void board_motor_set(unsigned side, int32_t mm_s);  /* closed-loop wheel speed, 0 brakes */
WEAK int board_motor_fault(void);                     /* a driver's fault pin (over-current, stall) */
WEAK int32_t board_encoder_ticks(unsigned side);      /* signed, since power-up */
WEAK uint32_t board_battery_mv(void);
WEAK int board_bumper_pressed(void);
WEAK int board_can_send(uint16_t id, const uint8_t *data, uint8_t length); /* 0: queued in a mailbox */
WEAK int board_can_take_error(void);                  /* error-passive or bus-off since the last call */
WEAK uint16_t board_entropy16(void);                  /* e.g. the low bits of a floating ADC input */
WEAK void board_init(void);
WEAK void board_wait_for_interrupt(void);

WEAK int32_t board_tof_read_mm(unsigned sensor) { (void)sensor; return -1; }
WEAK void board_motor_set(unsigned side, int32_t mm_s) { (void)side; (void)mm_s; }
WEAK int board_motor_fault(void) { return 0; }
WEAK int32_t board_encoder_ticks(unsigned side) { (void)side; return 0; }
WEAK uint32_t board_battery_mv(void) { return 7400u; }
WEAK int board_bumper_pressed(void) { return 0; }
WEAK int board_can_send(uint16_t id, const uint8_t *data, uint8_t length) { (void)id; (void)data; (void)length; return 0; }
WEAK int board_can_take_error(void) { return 0; }
WEAK uint16_t board_entropy16(void) { return 0x5EEDu; }
WEAK void board_init(void) {}
WEAK void board_wait_for_interrupt(void) {}

/* --- interrupts ---------------------------------------------------------------------------- */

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

/* Called by the CAN driver's receive interrupt for every frame that passed the acceptance filter
 * (identifiers 0x000 and COLONY_CAN_ID(COLONY_KIND_COMMAND, ROBOT_ID) are all the robot needs). */
void board_can_received(uint16_t id, const uint8_t *data, uint8_t length);
void board_can_received(uint16_t id, const uint8_t *data, uint8_t length)
{
    uint8_t next = (uint8_t)((rx_head + 1u) % RX_QUEUE);
    unsigned i;
    if (next == rx_tail || length > 8u) {
        return; /* full: the frame is lost, and the host counts its report missing */
    }
    rx_queue[rx_head].id = id;
    rx_queue[rx_head].length = length;
    for (i = 0u; i < length; ++i) {
        rx_queue[rx_head].data[i] = data[i];
    }
    rx_head = next;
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

static void hal_read_odometry(void *context, int32_t travel_mm[2])
{
    unsigned side;
    (void)context;
    for (side = 0u; side < 2u; ++side) {
        travel_mm[side] = (int32_t)((int64_t)board_encoder_ticks(side) * 100 / ENCODER_TICKS_PER_MM_X100);
    }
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

static colony_firmware_t firmware;

int main(void)
{
    colony_hal_t hal;
    colony_fw_config_t config;
    hal.context = NULL;
    hal.now_ms = hal_now_ms;
    hal.read_ranges = hal_read_ranges;
    hal.read_sensor_status = hal_read_sensor_status;
    hal.set_wheels = hal_set_wheels;
    hal.read_odometry = hal_read_odometry;
    hal.read_health = hal_read_health;
    hal.random16 = hal_random16;
    hal.send_can = hal_send_can;
    hal.send_serial = hal_send_serial;
    board_init();
    colony_fw_default_config(&config, ROBOT_ID, COLONY_WIRE_CAN);
    if (colony_fw_init(&firmware, &hal, &config) != COLONY_OK) {
        for (;;) {
            board_wait_for_interrupt(); /* a wrong configuration: never drive */
        }
    }
    colony_fw_boot(&firmware);
    for (;;) {
        while (rx_tail != rx_head) {
            rx_frame_t frame;
            unsigned i;
            frame.id = rx_queue[rx_tail].id;
            frame.length = rx_queue[rx_tail].length;
            for (i = 0u; i < frame.length; ++i) {
                frame.data[i] = rx_queue[rx_tail].data[i];
            }
            rx_tail = (uint8_t)((rx_tail + 1u) % RX_QUEUE);
            colony_fw_on_can(&firmware, frame.id, frame.data, frame.length, 0);
        }
        colony_fw_poll(&firmware);
        board_wait_for_interrupt(); /* SysTick or a CAN frame wakes the loop within 1 ms */
    }
}
