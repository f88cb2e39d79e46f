/*
 * Convoy robot firmware: two wheels with encoders, a speed PID per wheel every 50 ms, and
 * the Convoy serial protocol (api-spec/serial-protocol.md) with its 500 ms watchdog.
 *
 * Pins, wheel constants and PID gains: robot_config.h. Build: `make -C firmware`.
 */
#include "robot_config.h"
#include "link.h"

#include <avr/eeprom.h>

/* A wheel: its pins, encoder count and speed PID. */
struct Wheel {
    uint8_t pin_pwm, pin_in1, pin_in2, pin_enc_b;
    int8_t direction;
    volatile int16_t counts; /* encoder counts since the last PID tick (ISR side) */
    float integral;          /* PID integral of the speed error, rad */
    float last_error;        /* rad/s */
    int16_t duty;            /* signed PWM duty applied, -PWM_MAX..PWM_MAX */
};

static Wheel left_wheel = {PIN_LEFT_PWM, PIN_LEFT_IN1, PIN_LEFT_IN2, PIN_LEFT_ENC_B,
                           LEFT_DIRECTION, 0, 0.0f, 0.0f, 0};
static Wheel right_wheel = {PIN_RIGHT_PWM, PIN_RIGHT_IN1, PIN_RIGHT_IN2, PIN_RIGHT_ENC_B,
                            RIGHT_DIRECTION, 0, 0.0f, 0.0f, 0};
static link_t link_state;
static uint32_t last_pid_ms;

static const float PID_PERIOD_S = PID_PERIOD_MS / 1000.0f;
static const float RAD_PER_COUNT = 6.2831853f / ENCODER_COUNTS_PER_REV;

#ifdef LINK_KEY
/* EEPROM address of the authenticated link's counter ceiling (erased EEPROM reads 0xFF..). */
static uint32_t *const CEILING_ADDRESS = (uint32_t *)0;

static void store_ceiling(uint32_t ceiling) { eeprom_update_dword(CEILING_ADDRESS, ceiling); }
#endif

static void count_left() { left_wheel.counts += digitalRead(PIN_LEFT_ENC_B) ? 1 : -1; }
static void count_right() { right_wheel.counts += digitalRead(PIN_RIGHT_ENC_B) ? 1 : -1; }

/* Drives the H-bridge: the sign of duty selects the direction, zero coasts. */
static void apply_duty(Wheel &wheel, int16_t duty)
{
    wheel.duty = duty;
    int16_t oriented = wheel.direction > 0 ? duty : -duty;
    digitalWrite(wheel.pin_in1, oriented > 0 ? HIGH : LOW);
    digitalWrite(wheel.pin_in2, oriented < 0 ? HIGH : LOW);
    analogWrite(wheel.pin_pwm, oriented >= 0 ? oriented : -oriented);
}

/* One PID step: set-point in mrad/s, measured speed from the encoder counts of the period. */
static void regulate(Wheel &wheel, int16_t setpoint_mrad_s, uint8_t stopped)
{
    noInterrupts();
    int16_t counts = wheel.counts;
    wheel.counts = 0;
    interrupts();
    if (stopped) {
        wheel.integral = 0.0f;
        wheel.last_error = 0.0f;
        apply_duty(wheel, 0);
        return;
    }
    float setpoint = setpoint_mrad_s / 1000.0f;
    float measured = wheel.direction * counts * RAD_PER_COUNT / PID_PERIOD_S;
    float error = setpoint - measured;
    float feed_forward = setpoint * (PWM_MAX / WHEEL_SPEED_AT_FULL_DUTY);
    float derivative = (error - wheel.last_error) / PID_PERIOD_S;
    wheel.last_error = error;
    float next_integral = wheel.integral + error * PID_PERIOD_S;
    float output = feed_forward + PID_KP * error + PID_KI * next_integral + PID_KD * derivative;
    /* Anti-windup: integrate only while the output is not saturated. */
    if (output > PWM_MAX) {
        output = PWM_MAX;
    } else if (output < -PWM_MAX) {
        output = -PWM_MAX;
    } else {
        wheel.integral = next_integral;
    }
    apply_duty(wheel, (int16_t)(output >= 0 ? output + 0.5f : output - 0.5f));
}

void setup()
{
    const Wheel *wheels[] = {&left_wheel, &right_wheel};
    for (const Wheel *wheel : wheels) {
        pinMode(wheel->pin_pwm, OUTPUT);
        pinMode(wheel->pin_in1, OUTPUT);
        pinMode(wheel->pin_in2, OUTPUT);
        pinMode(wheel->pin_enc_b, INPUT_PULLUP);
    }
    pinMode(PIN_LEFT_ENC_A, INPUT_PULLUP);
    pinMode(PIN_RIGHT_ENC_A, INPUT_PULLUP);
    apply_duty(left_wheel, 0);
    apply_duty(right_wheel, 0);
    attachInterrupt(digitalPinToInterrupt(PIN_LEFT_ENC_A), count_left, RISING);
    attachInterrupt(digitalPinToInterrupt(PIN_RIGHT_ENC_A), count_right, RISING);
    link_init(&link_state);
#ifdef LINK_KEY
    uint32_t ceiling = eeprom_read_dword(CEILING_ADDRESS);
    if (!link_set_key(&link_state, LINK_KEY, ceiling == 0xFFFFFFFFUL ? 0 : ceiling,
                      store_ceiling)) {
        /* A malformed key: never drive the motors. */
        for (;;) {
        }
    }
#endif
    Serial.begin(LINK_BAUD);
    last_pid_ms = millis();
}

void loop()
{
    uint8_t reply[LINK_MAX_FRAME_LEN];
    while (Serial.available() > 0) {
        uint8_t len = link_receive(&link_state, (uint8_t)Serial.read(), millis(), reply);
        if (len > 0) {
            Serial.write(reply, len);
        }
    }
    uint32_t now = millis();
    if (now - last_pid_ms >= PID_PERIOD_MS) {
        last_pid_ms += PID_PERIOD_MS;
        link_watchdog(&link_state, now, WATCHDOG_TIMEOUT_MS);
        regulate(left_wheel, link_state.setpoint.left_mrad_s, link_state.tripped);
        regulate(right_wheel, link_state.setpoint.right_mrad_s, link_state.tripped);
    }
}
