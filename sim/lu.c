/* lu.c - a small dense LU with partial pivoting (see lu.h).
 *
 * The factorisation swaps whole rows (the multipliers already stored move
 * with their rows, as LAPACK's dgetrf does), so a solve applies every swap
 * to b first, then both triangles (dgetrs). Interleaving the swaps with
 * the elimination, as LINPACK's dgesl does, belongs to a factorisation
 * that leaves the stored multipliers in place: with this one it solved a
 * different system whenever a pivot moved (gauss sigma 1 deg, 128 modes:
 * 0.2 % of some points' values). The reference solver (tests/ref) has its
 * own LU on purpose: it shares no code with the engine it judges. */
#include <math.h>
#include <stddef.h>

#include "lu.h"

/* The factorisation is compute bound once a mode's matrix is in cache
 * (the memory-bound assembly gains nothing from it): on x86-64 GCC builds
 * an AVX2 copy next to the baseline one and picks at load time (gauss 1
 * deg: the factorisation 15 -> 8 % of an evaluation, about 5 % in all).
 * Both give the same values bit for bit: ISO C mode (-std=c11) keeps GCC
 * from contracting a * b + c into one FMA, so the wider lanes do the
 * same operations. */
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && !defined(__SANITIZE_ADDRESS__)
#define LU_CLONES __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define LU_CLONES
#endif

LU_CLONES
int sim_lu_factor(double *a, int n, int *piv)
{
    for (int k = 0; k < n; k++) {
        int p = k;
        double big = fabs(a[(size_t)k * n + k]);
        for (int i = k + 1; i < n; i++)
            if (fabs(a[(size_t)i * n + k]) > big)
                big = fabs(a[(size_t)i * n + k]), p = i;
        if (!(big > 0.0))
            return -1;
        piv[k] = p;
        if (p != k)
            for (int j = 0; j < n; j++) {
                double t = a[(size_t)k * n + j];
                a[(size_t)k * n + j] = a[(size_t)p * n + j];
                a[(size_t)p * n + j] = t;
            }
        double d = a[(size_t)k * n + k];
        for (int i = k + 1; i < n; i++) {
            double f = a[(size_t)i * n + k] /= d;
            if (f == 0.0)
                continue;
            double *ri = a + (size_t)i * n, *rk = a + (size_t)k * n;
            for (int j = k + 1; j < n; j++)
                ri[j] -= f * rk[j];
        }
    }
    return 0;
}

/* Row by row with the sides innermost: every inner loop runs over
 * contiguous, independent values (a single side's column walk and dot
 * products were a third of an evaluation with 128 modes). */
LU_CLONES
void sim_lu_solve(const double *a, int n, const int *piv, double *b, int R)
{
    for (int k = 0; k < n; k++)
        if (piv[k] != k)
            for (int r = 0; r < R; r++) {
                double t = b[(size_t)k * R + r];
                b[(size_t)k * R + r] = b[(size_t)piv[k] * R + r];
                b[(size_t)piv[k] * R + r] = t;
            }
    for (int i = 1; i < n; i++) {
        double *bi = b + (size_t)i * R;
        const double *ai = a + (size_t)i * n;
        for (int k = 0; k < i; k++) {
            double l = ai[k];
            const double *bk = b + (size_t)k * R;
            for (int r = 0; r < R; r++)
                bi[r] -= l * bk[r];
        }
    }
    for (int i = n - 1; i >= 0; i--) {
        double *bi = b + (size_t)i * R;
        const double *ai = a + (size_t)i * n;
        for (int k = i + 1; k < n; k++) {
            double u = ai[k];
            const double *bk = b + (size_t)k * R;
            for (int r = 0; r < R; r++)
                bi[r] -= u * bk[r];
        }
        double d = ai[i];
        for (int r = 0; r < R; r++)
            bi[r] /= d;
    }
}
