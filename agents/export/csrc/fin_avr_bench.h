/*
 * fin_avr_bench.h - what the simavr benchmarks of an export share (not part of the export): USART0 output, which
 * simavr echoes, and a CPU-cycle counter on Timer1 (prescaler 1, overflows counted in an interrupt). Include it in
 * one translation unit only (it defines the Timer1 overflow interrupt).
 */
#ifndef FIN_AVR_BENCH_H
#define FIN_AVR_BENCH_H

#include <avr/interrupt.h>
#include <avr/io.h>
#include <stdint.h>
#include <string.h>

static volatile uint16_t fin_overflows;

ISR(TIMER1_OVF_vect) { fin_overflows++; }

static inline void fin_put(char c) {
    while (!(UCSR0A & (1 << UDRE0))) {
    }
    UDR0 = c;
}

static inline void fin_puts(const char *s) {
    while (*s) {
        fin_put(*s++);
    }
}

static inline void fin_putu(uint32_t v) {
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

static inline void fin_puthex(uint32_t v) {
    int shift;
    for (shift = 28; shift >= 0; shift -= 4) {
        fin_put("0123456789abcdef"[(v >> shift) & 0xF]);
    }
}

static inline void fin_timer_start(void) {
    TCCR1B = 0;
    TCNT1 = 0;
    fin_overflows = 0;
    TIFR1 = (1 << TOV1);
    TCCR1B = (1 << CS10);
}

static inline uint32_t fin_timer_read(void) {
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

/* "<name>" then each float's bits in hex, then a newline */
static inline void fin_put_floats(const char *name, const float *v, int n) {
    int j;
    fin_puts(name);
    for (j = 0; j < n; ++j) {
        uint32_t bits;
        memcpy(&bits, &v[j], sizeof bits);
        fin_put(' ');
        fin_puthex(bits);
    }
    fin_put('\n');
}

/* UART on, the Timer1 interrupt on; prints the timer's own overhead ("overhead <n>") */
static inline void fin_bench_start(void) {
    uint32_t cycles;
    UCSR0B = (1 << TXEN0);
    TIMSK1 = (1 << TOIE1);
    sei();
    fin_timer_start();
    cycles = fin_timer_read();
    fin_puts("overhead ");
    fin_putu(cycles);
    fin_put('\n');
}

#endif /* FIN_AVR_BENCH_H */
