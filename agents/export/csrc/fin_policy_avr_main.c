/*
 * fin_policy_avr_main.c - the ATmega2560 cycle count of an int8 export, run in simavr (not part of the export).
 *
 * fin_avr_inputs.h (written by agents/export/avr.py) holds recorded observations (and, for a residual policy, the
 * controller's commands) in flash. For each one this copies it to SRAM, runs the policy step with Timer1 counting
 * CPU cycles (prescaler 1, overflows counted in an interrupt) and prints over USART0, which simavr echoes:
 *     step <i> cycles <n> action <hex of each float's bits>
 * then "done" and sleeps with interrupts off, which ends the simulation. The timer's own overhead, measured around
 * an empty interval, is printed as "overhead <n>" and subtracted by the reader.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include <avr/sleep.h>
#include <stdint.h>
#include <string.h>

#include "fin_avr_inputs.h"
#include "fin_policy_q8.h"

static volatile uint16_t fin_overflows;

ISR(TIMER1_OVF_vect) { fin_overflows++; }

static void fin_put(char c) {
    while (!(UCSR0A & (1 << UDRE0))) {
    }
    UDR0 = c;
}

static void fin_puts(const char *s) {
    while (*s) {
        fin_put(*s++);
    }
}

static void fin_putu(uint32_t v) {
    char buf[11];
    int i = 0;
    do {
        buf[i++] = (char)('0' + v % 10);
        v /= 10;
    } while (v);
    while (i) {
        fin_put(buf[--i]);
    }
}

static void fin_puthex(uint32_t v) {
    int shift;
    for (shift = 28; shift >= 0; shift -= 4) {
        fin_put("0123456789abcdef"[(v >> shift) & 0xF]);
    }
}

static void fin_timer_start(void) {
    TCCR1B = 0;
    TCNT1 = 0;
    fin_overflows = 0;
    TIFR1 = (1 << TOV1);
    TCCR1B = (1 << CS10);
}

static uint32_t fin_timer_read(void) {
    uint16_t low;
    uint16_t high;
    cli();
    low = TCNT1;
    high = fin_overflows;
    if ((TIFR1 & (1 << TOV1)) && low < 0x8000) {
        high++;
    }
    TCCR1B = 0;
    sei();
    return ((uint32_t)high << 16) | low;
}

int main(void) {
    float obs[FIN_POLICY_Q8_OBS_DIM];
    float action[FIN_POLICY_Q8_ACT_DIM];
    uint32_t cycles;
    int i;
    int j;
    UCSR0B = (1 << TXEN0);
    TIMSK1 = (1 << TOIE1);
    sei();
    fin_timer_start();
    cycles = fin_timer_read();
    fin_puts("overhead ");
    fin_putu(cycles);
    fin_put('\n');
    for (i = 0; i < FIN_AVR_N_INPUTS; ++i) {
        memcpy_P(obs, FIN_AVR_OBS[i], sizeof obs);
#if FIN_POLICY_Q8_RESIDUAL
        {
            float controller[FIN_POLICY_Q8_ACT_DIM];
            memcpy_P(controller, FIN_AVR_CONTROLLER[i], sizeof controller);
            fin_timer_start();
            fin_policy_q8_residual(obs, controller, action);
            cycles = fin_timer_read();
        }
#else
        fin_timer_start();
        fin_policy_q8_step(obs, action);
        cycles = fin_timer_read();
#endif
        fin_puts("step ");
        fin_putu((uint32_t)i);
        fin_puts(" cycles ");
        fin_putu(cycles);
        fin_puts(" action");
        for (j = 0; j < FIN_POLICY_Q8_ACT_DIM; ++j) {
            uint32_t bits;
            memcpy(&bits, &action[j], sizeof bits);
            fin_put(' ');
            fin_puthex(bits);
        }
        fin_put('\n');
    }
    fin_puts("done\n");
    cli();
    sleep_mode();
    return 0;
}
