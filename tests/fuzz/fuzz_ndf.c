/* fuzz_ndf.c - the NDF spec strings of gonio sim/fit and the mock lab
 * ("gauss:sigma=10", "hybrid:..."): parsed or refused; a parsed spec
 * initialises and its density is finite and non-negative. */
#include <math.h>

#include "fuzz.h"
#include "ndf.h"
#include "sim.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char *text = fuzz_text(data, size), err[SIM_ERRLEN] = "";
    if (!text)
        return 0;
    sim_ndf_spec spec;
    if (sim_ndf_parse(text, &spec, err, sizeof err) == 0) {
        sim_ndf d;
        if (sim_ndf_init(&d, &spec, 1, err, sizeof err) == 0) {
            for (double c = 0.05; c <= 1.0; c += 0.05) {
                double v = sim_ndf_D(&d, c);
                if (!isfinite(v) || v < 0)
                    abort();
            }
            sim_ndf_free(&d);
        }
    } else if (!err[0]) {
        abort();
    }
    free(text);
    return 0;
}
