/* Cholesky factorisation and the two triangular solves. */
#include "linear_solve.h"

#include <math.h>

void cholesky_solve(int n, double *matrix, int stride, double *rhs) {
#define AT(r, c) matrix[(r) * stride + (c)]
    for (int c = 0; c < n; c++) {
        double diagonal = AT(c, c);
        for (int k = 0; k < c; k++) diagonal -= AT(c, k) * AT(c, k);
        diagonal = sqrt(diagonal);
        AT(c, c) = diagonal;
        for (int r = c + 1; r < n; r++) {
            double sum = AT(r, c);
            for (int k = 0; k < c; k++) sum -= AT(r, k) * AT(c, k);
            AT(r, c) = sum / diagonal;
        }
    }
    for (int r = 0; r < n; r++) {
        for (int k = 0; k < r; k++) rhs[r] -= AT(r, k) * rhs[k];
        rhs[r] /= AT(r, r);
    }
    for (int r = n - 1; r >= 0; r--) {
        for (int k = r + 1; k < n; k++) rhs[r] -= AT(k, r) * rhs[k];
        rhs[r] /= AT(r, r);
    }
#undef AT
}
