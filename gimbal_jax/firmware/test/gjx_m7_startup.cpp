// Cortex-M7 test image start-up for QEMU mps2-an500 (semihosting), instead of newlib's
// monitor start-up: a vector table, a bare reset handler that enables the FPU in CPACR
// before any float instruction, copies .data, clears .bss, runs the constructors, calls
// the checks and exits through semihosting with their status.
#include <stdint.h>

extern "C" {
extern uint32_t __data_load, __data_start, __data_end, __bss_start, __bss_end, __stack_top;
extern void (*__init_array_start[])();
extern void (*__init_array_end[])();
[[noreturn]] void Reset_Handler();
void Fault_Handler();
}
int gjx_selftest_main();

namespace {

int semihost(int op, const void* arg) {
  register int r0 asm("r0") = op;
  register const void* r1 asm("r1") = arg;
  asm volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

[[noreturn]] void semihost_exit(bool ok) {
  // SYS_EXIT (0x18): ADP_Stopped_ApplicationExit -> status 0, RunTimeErrorUnknown -> 1
  for (;;) semihost(0x18, reinterpret_cast<const void*>(ok ? 0x20026 : 0x20023));
}

volatile uint32_t* const kCpacr = reinterpret_cast<volatile uint32_t*>(0xE000ED88);
// CMSDK APB timer 0 of the MPS2 (25 MHz): CTRL +0, VALUE +4 (counts down), RELOAD +8
volatile uint32_t* const kTimer0 = reinterpret_cast<volatile uint32_t*>(0x40000000);

}  // namespace

void gjx_print(const char* s) { semihost(0x04, s); }  // SYS_WRITE0

// Instructions since start-up, +1 (never 0): QEMU -icount shift=0 runs one instruction per
// ns, and the 25 MHz timer ticks every 40 ns; resolution 40 instructions.
uint32_t gjx_ticks() { return (0xFFFFFFFFu - kTimer0[1]) * 40u + 1u; }

extern "C" void Fault_Handler() {
  gjx_print("FAIL hard fault\n");
  semihost_exit(false);
}

extern "C" [[noreturn]] void Reset_Handler() {
  *kCpacr |= 0xFu << 20;  // CP10, CP11: full access, before any float instruction
  asm volatile("dsb\n isb" ::: "memory");
  for (uint32_t *s = &__data_load, *d = &__data_start; d < &__data_end;) *d++ = *s++;
  for (uint32_t* d = &__bss_start; d < &__bss_end;) *d++ = 0;
  kTimer0[2] = 0xFFFFFFFFu;  // RELOAD
  kTimer0[1] = 0xFFFFFFFFu;  // VALUE
  kTimer0[0] = 1u;           // CTRL: enable
  for (void (**f)() = __init_array_start; f < __init_array_end; ++f) (*f)();
  semihost_exit(gjx_selftest_main() == 0);
}

using Handler = void (*)();
extern "C" __attribute__((section(".isr_vector"), used)) const Handler g_vectors[16] = {
    reinterpret_cast<Handler>(&__stack_top), Reset_Handler, Fault_Handler, Fault_Handler,
    Fault_Handler, Fault_Handler, Fault_Handler, nullptr, nullptr, nullptr, nullptr,
    Fault_Handler, Fault_Handler, nullptr, Fault_Handler, Fault_Handler};
