/* A generic interval virtual machine for motionspec.interval: compiled once, runs any tape.
 *
 * The program is an array of instructions (op, dst, a, b) over rows of two work arrays
 * (lower and upper bounds, `chunk` boxes per row) plus two doubles per instruction (the
 * constant of MULC/DIVC, or an output index for STORE). Every operation mirrors the function
 * of the same name in motionspec/interval/arith.py, expression by expression, in the same
 * order: arith.py is the specification (its module docstring gives the soundness rules), this
 * file only has to compute the same floats. native.py builds the program and checks the
 * library; it never sends an op this file does not implement (unknown ops return an error).
 *
 * Build flags (see native.py): -O2 -fno-fast-math -ffp-contract=off. Why:
 *  - -ffp-contract=off: GCC's default for GNU C is to fuse a*b+c into one FMA where the
 *    target has it (aarch64, x86-64 with -march). A fused result is rounded once instead of
 *    twice, so the bounds would differ from numpy's, which rounds every operation: the
 *    outward steps are still sound either way, but the exact operations are tested to give
 *    numpy's bits, and the rounding argument of arith.py is per operation.
 *  - -fno-fast-math (the default, stated so no one adds it): fast-math assumes there are no
 *    NaNs or infinities, so it would fold away the `x != x` poison tests and let min/max drop
 *    a NaN, and it reassociates sums, which changes the rounding: poison would turn into
 *    finite bounds. Unsound.
 *  - no -march=native: the library lives in a cache that another machine may share.
 * Dst rows never alias operand rows (native.py allocates the result row before freeing the
 * operands'), hence the restrict qualifiers, which let the compiler vectorise every loop of
 * the exact operations; operands may alias each other (x - x), which restrict allows for
 * pointers that are only read.
 */

#include <math.h>
#include <stdint.h>
#include <string.h>

#define IVM_ABI 1

/* op codes: must match native.py's _OPS */
enum {
    OP_COPY = 0, OP_NEG, OP_TWICE, OP_SQ, OP_INV, OP_SQRT, OP_EXP, OP_EXPM1, OP_LOG,
    OP_LOG1P, OP_SIN, OP_COS, OP_TAN, OP_ASIN, OP_ACOS, OP_ATAN, OP_SINH, OP_COSH, OP_TANH,
    OP_FABS, OP_FLOOR, OP_CEIL, OP_SIGN, OP_ADD, OP_SUB, OP_MUL, OP_DIV, OP_FMIN, OP_FMAX,
    OP_MULC, OP_DIVC, OP_STORE, OP_COUNT
};

#define EPS 0x1p-52
#define ABS_STEP 0x1p-900
#define LIBM_REL (16 * 0x1p-52)
#define LIBM_ABS (16 * 0x1p-900)
#define MAXF 1.7976931348623157e308
#define CRIT_ABS 1e-9
#define CRIT_REL 1e-14

/* Constants whose exact float values arith.py computes in Python at import; passed in by
 * native.py (ivm_run's `k`) rather than retyped here, so both engines use the same bits:
 * k[0] = 1/(2 pi), k[1] = 1/pi, k[2] = nextafter(pi/2, inf), k[3] = nextafter(pi, inf). */

int ivm_abi(void) { return IVM_ABI; }

/* arith.down / up / down_libm / up_libm: the same three roundings in the same order. */
static inline double down(double x) { double t = fabs(x) * -EPS; t -= ABS_STEP; return t + x; }
static inline double up(double x) { double t = fabs(x) * EPS; t += ABS_STEP; return t + x; }
static inline double down_libm(double x)
{
    double t = fabs(x) * -LIBM_REL; t -= LIBM_ABS; return t + x;
}
static inline double up_libm(double x)
{
    double t = fabs(x) * LIBM_REL; t += LIBM_ABS; return t + x;
}
/* np.minimum / np.maximum: NaN in either operand gives NaN (a NaN b fails the comparison and
 * is returned; a NaN a is returned by the second select). Written as two selects, which GCC
 * vectorises; `a <= b || a != a` is a branch, which it does not. */
static inline double nmin(double a, double b) { double r = a <= b ? a : b; return a != a ? a : r; }
static inline double nmax(double a, double b) { double r = a >= b ? a : b; return a != a ? a : r; }
/* Plain min/max (minpd/maxpd: either operand when one is NaN), for the products of mul and
 * div, whose NaN are handled by an explicit mask: where no product is NaN, numpy's nested
 * np.minimum gives the same value (only the sign of a zero may differ, and down/up map
 * +0 and -0 to the same bound); where one is, numpy's result is NaN, and so is ours. */
static inline double pmin(double a, double b) { return a < b ? a : b; }
static inline double pmax(double a, double b) { return a > b ? a : b; }
/* x, or p if p is NaN: chains of these selects vectorise; `(p != p) | (q != q)` on ints
 * becomes branches, which do not. */
static inline double nan_of(double p, double x) { return p != p ? p : x; }
static inline double nan4(double p1, double p2, double p3, double p4, double x)
{
    return nan_of(p4, nan_of(p3, nan_of(p2, nan_of(p1, x))));
}
/* np.sign: -1, 0 (keeping the zero), 1, NaN stays NaN */
static inline double sgn(double x) { return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : x); }
/* arith._contains on phases already moved out by the margin (False on NaN) */
static inline int contains(double tlo, double thi, double c) { return floor(thi - c) >= tlo - c; }

/* arith._phase_bounds */
static inline void phase(double lo, double hi, double inv_period, double *tlo, double *thi)
{
    double a = lo * inv_period, b = hi * inv_period;
    double m = nmax(fabs(a), fabs(b));
    m *= CRIT_REL;
    m += CRIT_ABS;
    *tlo = a - m;
    *thi = b + m;
}

#define LOOP for (int64_t j = 0; j < m; j++)

/* AVX2 where the CPU has it, chosen when the library is loaded (GCC function multi-
 * versioning): twice the lanes of the x86-64 baseline, and the same IEEE operations, so the
 * same results (AVX2 does not include FMA, and contraction is off anyway). */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define IVM_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define IVM_CLONES
#endif

/* One instruction over m boxes. */
IVM_CLONES static int step(int op, int64_t m, double *restrict rl, double *restrict rh,
                const double *restrict al, const double *restrict ah,
                const double *restrict bl, const double *restrict bh, double c,
                const double *k)
{
    const double nan = NAN;
    switch (op) {
    case OP_COPY:
        LOOP { rl[j] = al[j]; rh[j] = ah[j]; }
        break;
    case OP_NEG:
        LOOP { double l = al[j], h = ah[j]; rl[j] = -h; rh[j] = -l; }
        break;
    case OP_TWICE:
        LOOP { rl[j] = nmin(2.0 * al[j], MAXF); rh[j] = nmax(2.0 * ah[j], -MAXF); }
        break;
    case OP_SQ:
        LOOP {
            double l = al[j], h = ah[j];
            double mig = nmax(nmax(l, -h), 0.0), mag = nmax(-l, h);
            rl[j] = nmax(down(mig * mig), 0.0);
            rh[j] = up(mag * mag);
        }
        break;
    case OP_FABS:
        LOOP {
            double l = al[j], h = ah[j];
            rl[j] = nmax(nmax(l, -h), 0.0);
            rh[j] = nmax(-l, h);
        }
        break;
    case OP_INV:
        LOOP {
            double l = al[j], h = ah[j];
            double lo = down(1.0 / h), hi = up(1.0 / l);
            int bad = (l <= 0.0) & (h >= 0.0);
            rl[j] = bad ? nan : lo;
            rh[j] = bad ? nan : hi;
        }
        break;
    case OP_SQRT:
        LOOP {
            double l = al[j], h = ah[j];
            double lo = nmax(down_libm(sqrt(l)), 0.0), hi = up_libm(sqrt(h));
            rl[j] = l < 0.0 ? nan : lo;
            rh[j] = l < 0.0 ? nan : hi;
        }
        break;
    case OP_EXP:
        LOOP { rl[j] = nmax(down_libm(exp(al[j])), 0.0); rh[j] = up_libm(exp(ah[j])); }
        break;
    case OP_EXPM1:
        LOOP { rl[j] = nmax(down_libm(expm1(al[j])), -1.0); rh[j] = up_libm(expm1(ah[j])); }
        break;
    case OP_LOG:
        LOOP {
            double l = al[j], h = ah[j];
            double lo = down_libm(log(l)), hi = up_libm(log(h));
            int bad = !(l > 0.0);
            rl[j] = bad ? nan : lo;
            rh[j] = bad ? nan : hi;
        }
        break;
    case OP_LOG1P:
        LOOP {
            double l = al[j], h = ah[j];
            double lo = down_libm(log1p(l)), hi = up_libm(log1p(h));
            int bad = !(l > -1.0);
            rl[j] = bad ? nan : lo;
            rh[j] = bad ? nan : hi;
        }
        break;
    case OP_SIN:
        LOOP {
            double l = al[j], h = ah[j], tlo, thi;
            double s1 = sin(l), s2 = sin(h);
            phase(l, h, k[0], &tlo, &thi);
            double lo = contains(tlo, thi, 0.75) ? -1.0 : down_libm(nmin(s1, s2));
            double hi = contains(tlo, thi, 0.25) ? 1.0 : up_libm(nmax(s1, s2));
            rl[j] = nmax(lo, -1.0);
            rh[j] = nmin(hi, 1.0);
        }
        break;
    case OP_COS:
        LOOP {
            double l = al[j], h = ah[j], tlo, thi;
            double c1 = cos(l), c2 = cos(h);
            phase(l, h, k[0], &tlo, &thi);
            double lo = contains(tlo, thi, 0.5) ? -1.0 : down_libm(nmin(c1, c2));
            double hi = contains(tlo, thi, 0.0) ? 1.0 : up_libm(nmax(c1, c2));
            rl[j] = nmax(lo, -1.0);
            rh[j] = nmin(hi, 1.0);
        }
        break;
    case OP_TAN:
        LOOP {
            double l = al[j], h = ah[j], tlo, thi;
            phase(l, h, k[1], &tlo, &thi);
            double lo = down_libm(tan(l)), hi = up_libm(tan(h));
            int bad = contains(tlo, thi, 0.5) | (l != l) | (h != h);
            rl[j] = bad ? nan : lo;
            rh[j] = bad ? nan : hi;
        }
        break;
    case OP_ASIN:
        LOOP {
            double l = al[j], h = ah[j];
            double lo = nmax(down_libm(asin(l)), -k[2]), hi = nmin(up_libm(asin(h)), k[2]);
            int bad = !((l >= -1.0) & (h <= 1.0));
            rl[j] = bad ? nan : lo;
            rh[j] = bad ? nan : hi;
        }
        break;
    case OP_ACOS:
        LOOP {
            double l = al[j], h = ah[j];
            double lo = nmax(down_libm(acos(h)), 0.0), hi = nmin(up_libm(acos(l)), k[3]);
            int bad = !((l >= -1.0) & (h <= 1.0));
            rl[j] = bad ? nan : lo;
            rh[j] = bad ? nan : hi;
        }
        break;
    case OP_ATAN:
        LOOP {
            rl[j] = nmax(down_libm(atan(al[j])), -k[2]);
            rh[j] = nmin(up_libm(atan(ah[j])), k[2]);
        }
        break;
    case OP_SINH:
        LOOP { rl[j] = down_libm(sinh(al[j])); rh[j] = up_libm(sinh(ah[j])); }
        break;
    case OP_COSH:
        LOOP {
            double l = al[j], h = ah[j];
            double mig = nmax(nmax(l, -h), 0.0), mag = nmax(-l, h);
            rl[j] = nmax(down_libm(cosh(mig)), 1.0);
            rh[j] = up_libm(cosh(mag));
        }
        break;
    case OP_TANH:
        LOOP {
            rl[j] = nmax(down_libm(tanh(al[j])), -1.0);
            rh[j] = nmin(up_libm(tanh(ah[j])), 1.0);
        }
        break;
    case OP_FLOOR:
        LOOP { rl[j] = floor(al[j]); rh[j] = floor(ah[j]); }
        break;
    case OP_CEIL:
        LOOP { rl[j] = ceil(al[j]); rh[j] = ceil(ah[j]); }
        break;
    case OP_SIGN:
        LOOP { rl[j] = sgn(al[j]); rh[j] = sgn(ah[j]); }
        break;
    case OP_ADD:
        LOOP { rl[j] = down(al[j] + bl[j]); rh[j] = up(ah[j] + bh[j]); }
        break;
    case OP_SUB:
        LOOP { rl[j] = down(al[j] - bh[j]); rh[j] = up(ah[j] - bl[j]); }
        break;
    case OP_MUL:
        LOOP {
            double p1 = al[j] * bl[j], p2 = al[j] * bh[j], p3 = ah[j] * bl[j];
            double p4 = ah[j] * bh[j];
            double lo = nan4(p1, p2, p3, p4, pmin(pmin(p1, p2), pmin(p3, p4)));
            double hi = nan4(p1, p2, p3, p4, pmax(pmax(p1, p2), pmax(p3, p4)));
            rl[j] = down(lo);
            rh[j] = up(hi);
        }
        break;
    case OP_DIV:
        LOOP {
            double q1 = al[j] / bl[j], q2 = al[j] / bh[j], q3 = ah[j] / bl[j];
            double q4 = ah[j] / bh[j];
            double lo = nan4(q1, q2, q3, q4, pmin(pmin(q1, q2), pmin(q3, q4)));
            double hi = nan4(q1, q2, q3, q4, pmax(pmax(q1, q2), pmax(q3, q4)));
            /* z >= 0 iff bl <= 0 and bh >= 0 (false when either is NaN, as in numpy) */
            double z = bl[j] <= 0.0 ? bh[j] : -1.0;
            lo = down(lo);
            hi = up(hi);
            rl[j] = z >= 0.0 ? nan : lo;
            rh[j] = z >= 0.0 ? nan : hi;
        }
        break;
    case OP_FMIN:
        LOOP { rl[j] = nmin(al[j], bl[j]); rh[j] = nmin(ah[j], bh[j]); }
        break;
    case OP_FMAX:
        LOOP { rl[j] = nmax(al[j], bl[j]); rh[j] = nmax(ah[j], bh[j]); }
        break;
    case OP_MULC: /* arith.mul_const with an array constant (as the tape passes it) */
        LOOP {
            double p1 = al[j] * c, p2 = ah[j] * c;
            double lo = nan_of(p2, nan_of(p1, pmin(p1, p2)));
            double hi = nan_of(p2, nan_of(p1, pmax(p1, p2)));
            rl[j] = down(lo);
            rh[j] = up(hi);
        }
        break;
    case OP_DIVC: /* arith.div_const with an array constant */
        {
            int bad = !(c != 0.0);
            LOOP {
                double q1 = al[j] / c, q2 = ah[j] / c;
                double lo = nan_of(q2, nan_of(q1, pmin(q1, q2)));
                double hi = nan_of(q2, nan_of(q1, pmax(q1, q2)));
                lo = down(lo);
                hi = up(hi);
                rl[j] = bad ? nan : lo;
                rh[j] = bad ? nan : hi;
            }
        }
        break;
    default:
        return -1;
    }
    return 0;
}

/* Evaluate boxes [start, stop) of a program.
 *
 * code:   4 int32 per instruction: op, dst row, operand rows a, b (b unused by unary ops;
 *         for STORE: dst is the output row of `out`, a the work row stored)
 * param:  1 double per instruction: the constant of MULC / DIVC
 * consts: rows filled once per call (never reused by the program), bounds const_lo/hi
 * loads:  per chunk, row load_row[i] gets in[load_src[i] + load_step[i] * box] (step 0: the
 *         same point for every box, a broadcast input)
 * out:    (rows, n_total) row-major; STORE writes columns [start, stop)
 * work:   n_rows * chunk doubles each, private to this call
 * k:      the float constants of arith.py (see above)
 * Returns 0, or -1 on an unknown op (nothing then is valid).
 */
int ivm_run(int64_t n_code, const int32_t *code, const double *param,
            int64_t n_const, const int32_t *const_row, const double *const_lo,
            const double *const_hi,
            int64_t n_load, const int32_t *load_row, const int64_t *load_src,
            const int64_t *load_step, const double *in_lo, const double *in_hi,
            double *out_lo, double *out_hi, int64_t n_total,
            int64_t start, int64_t stop, int64_t chunk,
            double *w_lo, double *w_hi, const double *k)
{
    for (int64_t i = 0; i < n_const; i++) {
        double *rl = w_lo + (int64_t)const_row[i] * chunk, *rh = w_hi + (int64_t)const_row[i] * chunk;
        for (int64_t j = 0; j < chunk; j++) { rl[j] = const_lo[i]; rh[j] = const_hi[i]; }
    }
    for (int64_t s = start; s < stop; s += chunk) {
        int64_t m = stop - s < chunk ? stop - s : chunk;
        for (int64_t i = 0; i < n_load; i++) {
            double *rl = w_lo + (int64_t)load_row[i] * chunk;
            double *rh = w_hi + (int64_t)load_row[i] * chunk;
            if (load_step[i] == 0) {
                double l = in_lo[load_src[i]], h = in_hi[load_src[i]];
                for (int64_t j = 0; j < m; j++) { rl[j] = l; rh[j] = h; }
            } else {
                memcpy(rl, in_lo + load_src[i] + s, (size_t)m * sizeof(double));
                memcpy(rh, in_hi + load_src[i] + s, (size_t)m * sizeof(double));
            }
        }
        for (int64_t i = 0; i < n_code; i++) {
            const int32_t *ins = code + 4 * i;
            int op = ins[0];
            if (op == OP_STORE) {
                /* poison becomes the whole line at the outputs (IntervalFunction._evaluate) */
                const double *al = w_lo + (int64_t)ins[2] * chunk;
                const double *ah = w_hi + (int64_t)ins[2] * chunk;
                double *ol = out_lo + (int64_t)ins[1] * n_total + s;
                double *oh = out_hi + (int64_t)ins[1] * n_total + s;
                for (int64_t j = 0; j < m; j++) {
                    int bad = (al[j] != al[j]) | (ah[j] != ah[j]);
                    ol[j] = bad ? -INFINITY : al[j];
                    oh[j] = bad ? INFINITY : ah[j];
                }
                continue;
            }
            if (step(op, m, w_lo + (int64_t)ins[1] * chunk, w_hi + (int64_t)ins[1] * chunk,
                     w_lo + (int64_t)ins[2] * chunk, w_hi + (int64_t)ins[2] * chunk,
                     w_lo + (int64_t)ins[3] * chunk, w_hi + (int64_t)ins[3] * chunk,
                     param[i], k) != 0)
                return -1;
        }
    }
    return 0;
}
