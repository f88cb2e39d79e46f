/*
 * Firmware in the loop: runs the robot firmware (.elf) on simavr's ATmega328P at 16 MHz,
 * paced to wall-clock time, with
 *   - UART0 bridged to a pseudo-terminal whose slave is reachable at PORT_LINK (a symlink),
 *     so Convoy's serial link opens it exactly as a robot's port;
 *   - two simulated DC motors with encoders on the pins of convoy_robot/robot_config.h:
 *     wheel speed = duty / 255 * MOTOR_SPEED_AT_FULL_DUTY (deliberately not the firmware's
 *     nominal value, so the PID has to correct its feed-forward), encoder channel A pulsed
 *     on INT0/INT1 at ENCODER_COUNTS_PER_REV per revolution, channel B giving the direction.
 *
 * Usage: convoy-simavr FIRMWARE.elf PORT_LINK
 * stdout, one line per event (simulated time in microseconds):
 *   ready PORT_LINK                       the pty is up
 *   rx T_US HEX                           bytes the host wrote, as they enter the UART
 *   pwm T_US LEFT RIGHT                   signed PWM duty per wheel (-255..255) on change
 * The process exits when its parent dies, on SIGTERM, or when stdin reaches end of file.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <avr_ioport.h>
#include <avr_uart.h>
#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_irq.h>

#define F_CPU 16000000UL
/* Motor/encoder model step: 100 us of simulated time. */
#define STEP_CYCLES (F_CPU / 10000)
#define MOTOR_SPEED_AT_FULL_DUTY 11.0
#define MOTOR_TIME_CONSTANT_S 0.02
#define ENCODER_COUNTS_PER_REV 360.0
#define TWO_PI 6.283185307179586

/* ATmega328P data-space addresses of the registers the motors are read from. */
#define REG_PORTB 0x25
#define REG_PORTD 0x2B
#define REG_TCCR0A 0x44
#define REG_OCR0A 0x47
#define REG_OCR0B 0x48

static avr_t *avr;
static int master_fd = -1;
static volatile sig_atomic_t stop;
static int uart_xon = 1;
static uint8_t rx_fifo[4096];
static size_t rx_head, rx_len;
static uint8_t tx_buf[4096];
static size_t tx_len;

static uint64_t sim_us(void) { return avr->cycle / (F_CPU / 1000000UL); }

static void on_uart_out(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)param;
    if (tx_len < sizeof tx_buf) {
        tx_buf[tx_len++] = (uint8_t)value;
    }
}

static void on_xon(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)value; (void)param;
    uart_xon = 1;
}

static void on_xoff(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)value; (void)param;
    uart_xon = 0;
}

static void on_signal(int sig) { (void)sig; stop = 1; }

/* A simulated wheel: its H-bridge pins and encoder. */
typedef struct {
    uint8_t pwm_com_bit; /* COM0x1 bit of TCCR0A enabling the PWM output */
    uint8_t ocr;         /* OCR0x register */
    uint8_t pwm_port, pwm_bit;
    uint8_t in1_port, in1_bit, in2_port, in2_bit;
    char enc_a_port; uint8_t enc_a_bit;
    char enc_b_port; uint8_t enc_b_bit;
    double speed;        /* rad/s */
    double angle;        /* rad, since the last encoder count */
    int duty;            /* signed */
} wheel_t;

static int pin(uint8_t port, uint8_t bit) { return (avr->data[port] >> bit) & 1; }

static int wheel_duty(const wheel_t *w)
{
    int magnitude = (avr->data[REG_TCCR0A] >> w->pwm_com_bit) & 1
                        ? avr->data[w->ocr]
                        : (pin(w->pwm_port, w->pwm_bit) ? 255 : 0);
    int in1 = pin(w->in1_port, w->in1_bit), in2 = pin(w->in2_port, w->in2_bit);
    return in1 && !in2 ? magnitude : (in2 && !in1 ? -magnitude : 0);
}

static void set_input(char port, uint8_t bit, int level)
{
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(port), bit), level);
}

static void step_wheel(wheel_t *w, double dt)
{
    w->duty = wheel_duty(w);
    double target = w->duty / 255.0 * MOTOR_SPEED_AT_FULL_DUTY;
    w->speed += (target - w->speed) * (dt / MOTOR_TIME_CONSTANT_S);
    w->angle += w->speed * dt;
    double per_count = TWO_PI / ENCODER_COUNTS_PER_REV;
    if (w->angle >= per_count || w->angle <= -per_count) {
        int forward = w->angle > 0;
        w->angle += forward ? -per_count : per_count;
        set_input(w->enc_b_port, w->enc_b_bit, forward);
        set_input(w->enc_a_port, w->enc_a_bit, 1);
        set_input(w->enc_a_port, w->enc_a_bit, 0);
    }
}

static int open_pty(const char *link_path)
{
    int fd = posix_openpt(O_RDWR | O_NOCTTY);
    if (fd < 0 || grantpt(fd) || unlockpt(fd)) {
        perror("posix_openpt");
        return -1;
    }
    const char *slave = ptsname(fd);
    /* Hold the slave open (raw mode) so the master never reads EIO between host sessions. */
    int slave_fd = open(slave, O_RDWR | O_NOCTTY);
    struct termios tio;
    if (slave_fd < 0 || tcgetattr(slave_fd, &tio)) {
        perror("pty slave");
        return -1;
    }
    cfmakeraw(&tio);
    tcsetattr(slave_fd, TCSANOW, &tio);
    fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
    char tmp[4096];
    snprintf(tmp, sizeof tmp, "%s.new", link_path);
    unlink(tmp);
    if (symlink(slave, tmp) || rename(tmp, link_path)) {
        perror("symlink");
        return -1;
    }
    return fd;
}

/* Moves bytes between the pty and the UART; logs what the host wrote. */
static void pump_uart(void)
{
    if (rx_len == 0) {
        ssize_t n = read(master_fd, rx_fifo, sizeof rx_fifo);
        if (n > 0) {
            rx_head = 0;
            rx_len = (size_t)n;
            printf("rx %llu ", (unsigned long long)sim_us());
            for (ssize_t i = 0; i < n; i++) {
                printf("%02x", rx_fifo[i]);
            }
            printf("\n");
            fflush(stdout);
        }
    }
    avr_irq_t *input = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    while (rx_len > 0 && uart_xon) {
        avr_raise_irq(input, rx_fifo[rx_head++]);
        rx_len--;
    }
    if (tx_len > 0) {
        ssize_t n = write(master_fd, tx_buf, tx_len);
        if (n > 0) {
            memmove(tx_buf, tx_buf + n, tx_len - (size_t)n);
            tx_len -= (size_t)n;
        } else if (n < 0 && errno != EAGAIN) {
            tx_len = 0; /* nobody listening: the bytes are lost, as on a radio link */
        }
    }
}

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: %s FIRMWARE.elf PORT_LINK\n", argv[0]);
        return 2;
    }
    prctl(PR_SET_PDEATHSIG, SIGTERM);
    signal(SIGTERM, on_signal);
    signal(SIGINT, on_signal);
    signal(SIGPIPE, SIG_IGN);

    elf_firmware_t firmware;
    memset(&firmware, 0, sizeof firmware);
    if (elf_read_firmware(argv[1], &firmware)) {
        fprintf(stderr, "cannot read firmware %s\n", argv[1]);
        return 1;
    }
    avr = avr_make_mcu_by_name("atmega328p");
    if (!avr) {
        fprintf(stderr, "simavr has no atmega328p\n");
        return 1;
    }
    avr_init(avr);
    avr->frequency = F_CPU;
    avr->log = LOG_ERROR;
    avr_load_firmware(avr, &firmware);

    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            on_uart_out, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
                            on_xon, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
                            on_xoff, NULL);

    master_fd = open_pty(argv[2]);
    if (master_fd < 0) {
        return 1;
    }
    /* Pins of robot_config.h: left PWM D5 (OC0B) IN1 D7 IN2 D8, encoder A D2 B D4;
     * right PWM D6 (OC0A) IN1 D9 IN2 D10, encoder A D3 B D11. */
    wheel_t wheels[2] = {
        {5, REG_OCR0B, REG_PORTD, 5, REG_PORTD, 7, REG_PORTB, 0, 'D', 2, 'D', 4, 0, 0, 0},
        {7, REG_OCR0A, REG_PORTD, 6, REG_PORTB, 1, REG_PORTB, 2, 'D', 3, 'B', 3, 0, 0, 0},
    };
    printf("ready %s\n", argv[2]);
    fflush(stdout);

    struct timespec start;
    clock_gettime(CLOCK_MONOTONIC, &start);
    int last_left = 0, last_right = 0;
    uint64_t next_step = STEP_CYCLES;
    struct pollfd in = {.fd = STDIN_FILENO, .events = POLLIN};
    while (!stop) {
        int state = avr_run(avr);
        if (state == cpu_Done || state == cpu_Crashed) {
            fprintf(stderr, "firmware stopped (state %d)\n", state);
            return 1;
        }
        if (avr->cycle < next_step) {
            continue;
        }
        next_step += STEP_CYCLES;
        for (int i = 0; i < 2; i++) {
            step_wheel(&wheels[i], (double)STEP_CYCLES / F_CPU);
        }
        if (wheels[0].duty != last_left || wheels[1].duty != last_right) {
            last_left = wheels[0].duty;
            last_right = wheels[1].duty;
            printf("pwm %llu %d %d\n", (unsigned long long)sim_us(), last_left, last_right);
            fflush(stdout);
        }
        pump_uart();
        /* Pace simulated time to the wall clock (never run ahead by more than 1 ms). */
        struct timespec now;
        clock_gettime(CLOCK_MONOTONIC, &now);
        int64_t wall_us = (now.tv_sec - start.tv_sec) * 1000000LL
                          + (now.tv_nsec - start.tv_nsec) / 1000;
        int64_t ahead_us = (int64_t)sim_us() - wall_us;
        if (ahead_us > 1000) {
            struct timespec pause = {0, (long)(ahead_us - 500) * 1000};
            nanosleep(&pause, NULL);
        }
        if (poll(&in, 1, 0) > 0) {
            char scratch[64];
            if (read(STDIN_FILENO, scratch, sizeof scratch) <= 0) {
                break;
            }
        }
    }
    unlink(argv[2]);
    return 0;
}
