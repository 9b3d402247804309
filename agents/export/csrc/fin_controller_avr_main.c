/*
 * fin_controller_avr_main.c - the ATmega2560 cycle count of a whole exported controller (fin_controller_cycle:
 * pipeline, membership controller, int8 policy), run in simavr (not part of the export).
 *
 * fin_controller_avr_inputs.h (written by agents/export/avr.py) holds the launch state and the raw samples and
 * commands of recorded fin cycles in flash. After fin_controller_reset, each cycle is copied to SRAM and run with
 * Timer1 counting CPU cycles; the output, over USART0, is
 *     step <i> cycles <n> action <hex of each command float's bits: per fin thrust, lift, bias>
 * then "done". Built with FIN_REAL_FLOAT (avr-gcc's double is 32-bit) and FIN_CONTROLLER_Q8.
 */
#include <avr/pgmspace.h>
#include <avr/sleep.h>

#include "fin_avr_bench.h"
#include "fin_controller.h"
#include "fin_controller_avr_inputs.h"

int main(void) {
    static fin_samples samples;
    static fin_commands commands;
    fin_command out[FIN_N_FINS];
    float action[3 * FIN_N_FINS];
    uint32_t cycles;
    int i;
    int f;
    fin_bench_start();
    fin_controller_reset(FIN_AVR_LAUNCH, FIN_AVR_SPEED);
    for (i = 0; i < FIN_AVR_N_CYCLES; ++i) {
        memcpy_P(&samples, &FIN_AVR_SAMPLES[i], sizeof samples);
        memcpy_P(&commands, &FIN_AVR_COMMANDS[i], sizeof commands);
        fin_timer_start();
        fin_controller_cycle(&samples, &commands, out);
        cycles = fin_timer_read();
        for (f = 0; f < FIN_N_FINS; ++f) {
            action[3 * f] = out[f].thrust;
            action[3 * f + 1] = out[f].lift;
            action[3 * f + 2] = out[f].bias;
        }
        fin_puts("step ");
        fin_putu((uint32_t)i);
        fin_puts(" cycles ");
        fin_putu(cycles);
        fin_put_floats(" action", action, 3 * FIN_N_FINS);
    }
    fin_puts("done\n");
    cli();
    sleep_mode();
    return 0;
}
