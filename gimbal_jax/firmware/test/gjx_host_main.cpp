// Host entry of the vector-check program (built with -fsanitize=address,undefined).
#include <stdint.h>
#include <stdio.h>

int gjx_selftest_main();
void gjx_print(const char* s) { fputs(s, stdout); }
uint32_t gjx_ticks() { return 0; }
int main() { return gjx_selftest_main(); }
