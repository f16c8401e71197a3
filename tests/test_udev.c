/* test_udev.c - every line of the udev rules parses: comma-separated
 * KEY[{attr}] OP "value" pairs, keys udev knows, match operators (== !=)
 * only on match keys, assignment operators (= += -= :=) only on the
 * others, values double-quoted, and each rule with a match and an action. */
#include <ctype.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#define RULES "udev/60-goniolab.rules"

static const char *match_keys[] = {"ACTION", "DEVPATH", "KERNEL", "NAME", "SYMLINK", "SUBSYSTEM", "DRIVER",
                                   "ATTR", "SYSCTL", "KERNELS", "SUBSYSTEMS", "DRIVERS", "ATTRS", "TAGS", "ENV",
                                   "CONST", "TAG", "TEST", "PROGRAM", "RESULT", NULL};
static const char *assign_keys[] = {"NAME", "SYMLINK", "OWNER", "GROUP", "MODE", "SECLABEL", "ATTR", "SYSCTL",
                                    "ENV", "TAG", "RUN", "LABEL", "GOTO", "IMPORT", "OPTIONS", NULL};

static int known(const char *const *list, const char *k)
{
    for (int i = 0; list[i]; i++)
        if (!strcmp(list[i], k))
            return 1;
    return 0;
}

/* Parse one pair at *p; returns 0 and advances, or -1 with why. */
static int pair(const char **p, int *is_match, char *why, size_t len)
{
    const char *s = *p;
    while (*s == ' ')
        s++;
    char key[32];
    size_t k = 0;
    while ((isupper((unsigned char)*s) || *s == '_') && k + 1 < sizeof key)
        key[k++] = *s++;
    key[k] = '\0';
    if (!k) {
        snprintf(why, len, "no key at '%.20s'", s);
        return -1;
    }
    if (*s == '{') { /* ATTR{idVendor}, ENV{DEVTYPE}, IMPORT{builtin} */
        const char *e = strchr(s, '}');
        if (!e || e == s + 1) {
            snprintf(why, len, "%s: unterminated {attribute}", key);
            return -1;
        }
        s = e + 1;
    }
    static const char *ops[] = {"==", "!=", "+=", "-=", ":=", "=", NULL};
    int op = -1;
    for (int i = 0; ops[i] && op < 0; i++)
        if (!strncmp(s, ops[i], strlen(ops[i])))
            op = i;
    if (op < 0) {
        snprintf(why, len, "%s: no operator", key);
        return -1;
    }
    s += strlen(ops[op]);
    *is_match = op <= 1;
    if (!known(*is_match ? match_keys : assign_keys, key)) {
        snprintf(why, len, "%s is not a %s key", key, *is_match ? "match" : "assignment");
        return -1;
    }
    if (*s != '"' || !strchr(s + 1, '"')) {
        snprintf(why, len, "%s: value not in double quotes", key);
        return -1;
    }
    s = strchr(s + 1, '"') + 1;
    while (*s == ' ')
        s++;
    if (*s == ',')
        s++;
    else if (*s && *s != '\n') {
        snprintf(why, len, "%s: junk after the value: '%.20s'", key, s);
        return -1;
    }
    *p = s;
    return 0;
}

static void every_rule_parses(void **st)
{
    (void)st;
    FILE *f = fopen(RULES, "r");
    assert_non_null(f);
    char line[1024], why[160];
    int lineno = 0, rules = 0;
    while (fgets(line, sizeof line, f)) {
        lineno++;
        const char *p = line;
        while (*p == ' ')
            p++;
        if (*p == '#' || *p == '\n' || !*p)
            continue;
        int matches = 0, actions = 0;
        while (*p && *p != '\n') {
            int m;
            if (pair(&p, &m, why, sizeof why))
                fail_msg(RULES ":%d: %s", lineno, why);
            matches += m;
            actions += !m;
        }
        if (!matches || !actions)
            fail_msg(RULES ":%d: a rule needs a match and an action", lineno);
        rules++;
    }
    fclose(f);
    assert_int_equal(rules, 4);
}

/* The parser itself refuses what udev would. */
static void parser_refuses_bad_lines(void **st)
{
    (void)st;
    const char *bad[] = {"SUBSYSTEM=\"usb\", GROUP==\"gonio\"", "SUBSYSTEM==usb", "ATTR{==\"1\"", "FOO==\"x\"",
                         "SUBSYSTEM==\"usb\" GROUP=\"gonio\""};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        const char *p = bad[k];
        char why[160];
        int m, rc = 0;
        while (*p && rc == 0)
            rc = pair(&p, &m, why, sizeof why);
        if (rc == 0)
            fail_msg("accepted: %s", bad[k]);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(every_rule_parses),
        cmocka_unit_test(parser_refuses_bad_lines),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
