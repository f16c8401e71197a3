/* lu.h - a small dense LU with partial pivoting (internal to sim/).
 *
 * The plan engine factors I - A_m once per azimuthal mode and solves it
 * for every incidence at once. GSL's LU would call the error handler on a
 * singular matrix; this one says so in its return value. */
#ifndef SIM_LU_H
#define SIM_LU_H

/* Factor the n x n row-major matrix a in place into P a = L U (unit L
 * below the diagonal, U on and above it, rows swapped whole: piv[k] is
 * the row that step k swapped with row k). Returns 0, or -1 when a column
 * has no nonzero pivot (a is then partly factored and of no use). */
int sim_lu_factor(double *a, int n, int *piv);

/* Solve a x = b for R right-hand sides at once, b[i * R + r] (overwritten
 * with x), a and piv from sim_lu_factor. Cannot fail. */
void sim_lu_solve(const double *a, int n, const int *piv, double *b, int R);

#endif
