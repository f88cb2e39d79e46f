/*
 * Pin assignments, wheel and PID constants of one Convoy robot: the only file to edit when
 * building a robot (ATmega328P, Arduino Uno or Nano, 16 MHz; two DC motors on an H-bridge
 * such as an L298N or TB6612, each with a quadrature encoder).
 *
 * The firmware-in-the-loop harness (firmware/sim/convoy_simavr.c) wires its simulated motors
 * to these same pins; change both together.
 */
#ifndef CONVOY_ROBOT_CONFIG_H
#define CONVOY_ROBOT_CONFIG_H

/* Serial link (Bluetooth module or USB), see api-spec/serial-protocol.md. */
#define LINK_BAUD 115200UL

/* Left motor: PWM pin (Timer0 OC0B) and H-bridge direction inputs. */
#define PIN_LEFT_PWM 5
#define PIN_LEFT_IN1 7
#define PIN_LEFT_IN2 8
/* Right motor: PWM pin (Timer0 OC0A) and H-bridge direction inputs. */
#define PIN_RIGHT_PWM 6
#define PIN_RIGHT_IN1 9
#define PIN_RIGHT_IN2 10

/* Encoders: channel A on an external-interrupt pin (counted on rising edges), channel B read
 * in the interrupt for the direction (B high on a rising A edge = forward). */
#define PIN_LEFT_ENC_A 2  /* INT0 */
#define PIN_LEFT_ENC_B 4
#define PIN_RIGHT_ENC_A 3 /* INT1 */
#define PIN_RIGHT_ENC_B 11
/* Flip a wheel's sign if its motor or encoder is mounted mirrored (1 or -1). */
#define LEFT_DIRECTION 1
#define RIGHT_DIRECTION 1

/* Encoder rising edges of channel A per wheel revolution (motor CPR x gear ratio). */
#define ENCODER_COUNTS_PER_REV 360.0f

/* Wheel speed at full PWM duty (rad/s), the feed-forward model: duty = 255 * w / W_MAX. */
#define WHEEL_SPEED_AT_FULL_DUTY 10.0f

/* PID per wheel on the wheel speed (rad/s in, PWM duty counts out), every PID_PERIOD_MS. */
#define PID_PERIOD_MS 50
#define PID_KP 3.0f
#define PID_KI 40.0f
#define PID_KD 0.0f
/* Largest PWM duty (0-255). */
#define PWM_MAX 255

/* Stop both wheels when no valid Command arrived for this long (protocol WATCHDOG_TIMEOUT). */
#define WATCHDOG_TIMEOUT_MS 500

/*
 * Link authentication (api-spec/serial-protocol.md, version 2): define LINK_KEY as the
 * robot's key, the same 32 hex digits as its `key` in the server's config, to accept only
 * authenticated frames; leave it undefined for an open link (version 1). It can also be given
 * when building: `make -C firmware LINK_KEY=00112233445566778899aabbccddeeff`.
 */
#ifndef LINK_KEY
/* #define LINK_KEY "00112233445566778899aabbccddeeff" */
#endif

#endif
