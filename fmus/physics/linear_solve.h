/* Dense linear solves the plants share: Cholesky for the symmetric positive definite mass matrices. */
#ifndef LINEAR_SOLVE_H
#define LINEAR_SOLVE_H

/* Solve M x = rhs in place for the symmetric positive definite n x n M: its lower triangle is read from `matrix`
 * (row-major, `stride` values a row) and overwritten by the Cholesky factor. */
void cholesky_solve(int n, double *matrix, int stride, double *rhs);

#endif
