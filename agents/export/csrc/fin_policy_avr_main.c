/*
 * fin_policy_avr_main.c - the ATmega2560 cycle count of an int8 export, run in simavr (not part of the export).
 *
 * fin_avr_inputs.h (written by agents/export/avr.py) holds recorded observations (and, for a residual policy, the
 * controller's commands) in flash. For each one this copies it to SRAM, runs the policy step with Timer1 counting
 * CPU cycles (prescaler 1, overflows counted in an interrupt) and prints over USART0, which simavr echoes:
 *     step <i> cycles <n> action <hex of each float's bits>
 * then "done" and sleeps with interrupts off, which ends the simulation. The timer's own overhead, measured around
 * an empty interval, is printed as "overhead <n>" and subtracted by the reader (fin_avr_bench.h).
 */
#include <avr/pgmspace.h>
#include <avr/sleep.h>

#include "fin_avr_bench.h"
#include "fin_avr_inputs.h"
#include "fin_policy_q8.h"

int main(void) {
    float obs[FIN_POLICY_Q8_OBS_DIM];
    float action[FIN_POLICY_Q8_ACT_DIM];
    uint32_t cycles;
    int i;
    fin_bench_start();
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
        fin_put_floats(" action", action, FIN_POLICY_Q8_ACT_DIM);
    }
    fin_puts("done\n");
    cli();
    sleep_mode();
    return 0;
}
