// Host test driver of the native plant (tests/test_native_plant.py builds it with
// -fsanitize=address,undefined: an ASan runtime cannot be loaded into Python by ctypes).
// stdin (native byte order): GjxPlantParams, the state (16 doubles), int32 k, double dt,
// then k periods of (voltage[2], tau_d[2]) doubles.  stdout: per period the state after it
// (16 doubles) and its GjxPlantInfo (20 doubles).  Exit status 1 on short input or a
// refused step.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <vector>

#include "gjx_plant.hpp"

namespace {
bool read_all(void* dst, std::size_t n) { return std::fread(dst, 1, n, stdin) == n; }
}  // namespace

int main() {
    std::vector<unsigned char> params(gjx_plant_sizeof_params());
    std::vector<double> state(gjx_plant_sizeof_state() / sizeof(double));
    std::vector<double> info(gjx_plant_sizeof_info() / sizeof(double));
    std::int32_t k = 0;
    double dt = 0.0;
    if (!read_all(params.data(), params.size()) ||
        !read_all(state.data(), state.size() * sizeof(double)) || !read_all(&k, sizeof k) ||
        !read_all(&dt, sizeof dt) || k < 0)
        return 1;
    for (std::int32_t i = 0; i < k; ++i) {
        double in[4];
        if (!read_all(in, sizeof in)) return 1;
        if (gjx_plant_step(reinterpret_cast<const GjxPlantParams*>(params.data()),
                           reinterpret_cast<GjxPlantState*>(state.data()), in, in + 2, dt,
                           reinterpret_cast<GjxPlantInfo*>(info.data())) != 0)
            return 1;
        std::fwrite(state.data(), sizeof(double), state.size(), stdout);
        std::fwrite(info.data(), sizeof(double), info.size(), stdout);
    }
    return 0;
}
