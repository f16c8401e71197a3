/* fuzz_request.c - a scan request (daemon/plan.c, jansson): parsed against
 * the built-in mock lab's config, planned when it parses, and written back
 * as JSON that parses again to the same plan size. */
#include <stdio.h>

#include "config.h"
#include "fuzz.h"
#include "plan.h"

static gd_config cfg;

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc, (void)argv;
    char err[GD_ERRLEN];
    if (gd_config_load(&cfg, "mock", gd_mocklab_ini, err, sizeof err))
        abort();
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char err[GD_ERRLEN] = "";
    char *text = fuzz_text(data, size);
    if (!text)
        return 0;
    gd_request r, again;
    gd_plan p, q;
    if (gd_request_parse(text, &cfg, &r, err, sizeof err) == 0) {
        char *js = gd_request_json(&r);
        if (!js || gd_request_parse(js, &cfg, &again, err, sizeof err))
            abort(); /* what we store must read back */
        if (gd_plan_build(&r, -175, 175, 8, &p, err, sizeof err) == 0) {
            if (gd_plan_build(&again, -175, 175, 8, &q, err, sizeof err) || q.n != p.n)
                abort();
            gd_plan_free(&q);
            gd_plan_free(&p);
        }
        free(js);
    } else if (!err[0]) {
        abort(); /* a refusal says why */
    }
    free(text);
    return 0;
}
