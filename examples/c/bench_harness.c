/* Pure C timing harness for a function of a ctr_casadi generated library (used by
 * `python -m ctr_casadi.bench`).
 *
 *   bench_harness LIB.so FUNCTION MODE INPUT.bin OUTPUT.bin REPEATS [wall|cpu [TIMES.bin]]
 *
 * INPUT.bin: doubles; the first is the number of records S, then S records, each the
 * concatenation of all inputs of FUNCTION (nonzeros, CasADi order). MODE:
 *   cold  every call uses its record as given;
 *   warm  calls run in record order and each call's input named z0 (the guess; else the last
 *         input) is replaced by the previous call's first output (the unknowns z), from record 1
 *         on (a solve's cold_start input stays as the record gives it);
 *   fixed the same as cold (for functions without a guess);
 *   carry  for <name>_warm_step(..., z0, J0) -> (z, tip, R, J, ...): calls run in record order and
 *         the last two inputs (z0, J0) are replaced by the previous call's outputs 0 and 3 (z, J),
 *         from record 1 on (record 0 gives the starting z0 and J0, e.g. zeros);
 *   carry2 the same, but z0 is extrapolated linearly from the two previous calls,
 *         z0 = 2 z_{k-1} - z_{k-2} (from record 2 on; record 1 uses z_0);
 *   carry3 the same, extrapolated quadratically from the three previous calls,
 *         z0 = 3 z_{k-1} - 3 z_{k-2} + z_{k-3} (from record 3 on; before, as carry2);
 *   carry4 the same, extrapolated cubically from the four previous calls,
 *         z0 = 4 z_{k-1} - 6 z_{k-2} + 4 z_{k-3} - z_{k-4} (from record 4 on; before, as carry3);
 *   carrygood as carry, but (z0, J0) come from the latest call that converged (a controller that
 *         keeps its last good state after a miss); before any converged, from the record.
 * The path is run REPEATS times; each call is timed with CLOCK_MONOTONIC ("wall", the default) or
 * CLOCK_THREAD_CPUTIME_ID ("cpu": the thread's CPU time, which other processes on shared, loaded
 * cores inflate less). OUTPUT.bin receives
 * the outputs (all, concatenated) of the last repetition, one record per call; TIMES.bin, if
 * given, every call's time in microseconds (doubles, in call order: repetition by repetition).
 * Prints one JSON line: median/mean/min, p99, p99.9 and max microseconds per call (the
 * percentiles by the nearest-rank rule), calls, and how many calls reported converged (the output
 * named "converged" > 0.5, else the last output) in the last repetition.
 */
#define _POSIX_C_SOURCE 199309L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef long long int casadi_int;
typedef int (*eval_t)(const double **, double **, casadi_int *, double *, int);
typedef int (*work_t)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);
typedef casadi_int (*count_t)(void);
typedef const casadi_int *(*sparsity_t)(casadi_int);
typedef const char *(*name_t)(casadi_int);
typedef int (*checkout_t)(void);
typedef void (*void_t)(void);
typedef void (*release_t)(int);

static void *symbol(void *lib, const char *name, const char *suffix) {
  char buffer[512];
  snprintf(buffer, sizeof buffer, "%s%s", name, suffix);
  void *s = dlsym(lib, buffer);
  if (!s) { fprintf(stderr, "missing symbol %s\n", buffer); exit(2); }
  return s;
}

/* Nonzeros of a CasADi (compressed) sparsity pattern: {nrow, ncol, 1} is dense, else
   {nrow, ncol, colind[0] = 0, ..., colind[ncol], row...}. */
static casadi_int nnz(const casadi_int *sp) {
  casadi_int nrow = sp[0], ncol = sp[1];
  if (sp[2] == 1) return nrow * ncol;
  return sp[2 + ncol];
}

static int compare(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

/* Index of the q-quantile of n sorted values by the nearest-rank rule: ceil(q n) - 1. */
static long rank(long n, double q) {
  long k = (long)(q * n);
  if ((double)k < q * n) ++k;
  return k < 1 ? 0 : k - 1;
}

int main(int argc, char **argv) {
  if (argc < 7 || argc > 9 || (argc >= 8 && strcmp(argv[7], "wall") != 0 && strcmp(argv[7], "cpu") != 0)) {
    fprintf(stderr, "usage: %s LIB.so FUNCTION cold|warm|fixed|carry|carry2|carry3|carry4|carrygood INPUT.bin OUTPUT.bin REPEATS "
            "[wall|cpu [TIMES.bin]]\n", argv[0]);
    return 2;
  }
  clockid_t clock = argc >= 8 && strcmp(argv[7], "cpu") == 0 ? CLOCK_THREAD_CPUTIME_ID : CLOCK_MONOTONIC;
  const char *fname = argv[2], *mode = argv[3];
  int warm = strcmp(mode, "warm") == 0, repeats = atoi(argv[6]);
  /* the degree of the polynomial extrapolation of z0 (0: the previous z itself) */
  int extrapolate = strcmp(mode, "carry2") == 0 ? 1 : strcmp(mode, "carry3") == 0 ? 2 : strcmp(mode, "carry4") == 0 ? 3 : 0;
  int keep_good = strcmp(mode, "carrygood") == 0;
  int carry = strcmp(mode, "carry") == 0 || extrapolate || keep_good;
  void *lib = dlopen(argv[1], RTLD_NOW);
  if (!lib) { fprintf(stderr, "%s\n", dlerror()); return 2; }
  eval_t eval = (eval_t)symbol(lib, fname, "");
  work_t work = (work_t)symbol(lib, fname, "_work");
  count_t n_in_f = (count_t)symbol(lib, fname, "_n_in"), n_out_f = (count_t)symbol(lib, fname, "_n_out");
  sparsity_t sp_in = (sparsity_t)symbol(lib, fname, "_sparsity_in"), sp_out = (sparsity_t)symbol(lib, fname, "_sparsity_out");
  ((void_t)symbol(lib, fname, "_incref"))();
  int mem = ((checkout_t)symbol(lib, fname, "_checkout"))();
  casadi_int n_in = n_in_f(), n_out = n_out_f(), sz_arg, sz_res, sz_iw, sz_w;
  work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const double **arg = malloc(sizeof(double *) * (sz_arg + 1));
  double **res = malloc(sizeof(double *) * (sz_res + 1));
  casadi_int *iw = malloc(sizeof(casadi_int) * (sz_iw + 1));
  double *w = malloc(sizeof(double) * (sz_w + 1));
  casadi_int in_size = 0, out_size = 0, in_off[64], out_off[64];
  for (casadi_int i = 0; i < n_in; ++i) { in_off[i] = in_size; in_size += nnz(sp_in(i)); }
  for (casadi_int i = 0; i < n_out; ++i) { out_off[i] = out_size; out_size += nnz(sp_out(i)); }
  name_t name_out = (name_t)symbol(lib, fname, "_name_out");
  casadi_int flag = out_size - 1; /* the "converged" output's value, else the last value */
  for (casadi_int i = 0; i < n_out; ++i)
    if (name_out(i) && strcmp(name_out(i), "converged") == 0) flag = out_off[i];
  name_t name_in = (name_t)symbol(lib, fname, "_name_in");
  casadi_int z_input = n_in - 1; /* the input named "z0" (the solves also take cold_start after it) */
  for (casadi_int i = 0; i < n_in; ++i)
    if (name_in(i) && strcmp(name_in(i), "z0") == 0) z_input = i;
  casadi_int n_z = nnz(sp_in(carry ? n_in - 2 : z_input));
  casadi_int n_j = carry ? nnz(sp_in(n_in - 1)) : 0;
  if (carry && (n_out < 4 || nnz(sp_out(3)) != n_j || nnz(sp_out(0)) != n_z)) {
    fprintf(stderr, "mode %s needs outputs z (0) and J (3) matching inputs z0, J0\n", mode);
    return 2;
  }

  FILE *f = fopen(argv[4], "rb");
  if (!f) { perror(argv[4]); return 2; }
  double count;
  if (fread(&count, sizeof(double), 1, f) != 1) return 2;
  long S = (long)count;
  double *input = malloc(sizeof(double) * S * in_size), *output = malloc(sizeof(double) * S * out_size);
  if (fread(input, sizeof(double), S * in_size, f) != (size_t)(S * in_size)) { fprintf(stderr, "short input\n"); return 2; }
  fclose(f);
  double *guess = malloc(sizeof(double) * (n_z + 1)), *carried = malloc(sizeof(double) * (n_j + 1));
  double *times = malloc(sizeof(double) * S * repeats);
  long converged = 0;
  for (int rep = 0; rep < repeats; ++rep) {
    converged = 0;
    long good = -1; /* the latest converged call of this repetition (carrygood) */
    for (long k = 0; k < S; ++k) {
      double *record = input + k * in_size, *out = output + k * out_size;
      for (casadi_int i = 0; i < n_in; ++i) arg[i] = record + in_off[i];
      if (warm && k > 0) {
        memcpy(guess, output + (k - 1) * out_size + out_off[0], sizeof(double) * n_z);
        arg[z_input] = guess;
      }
      if (carry && k > 0 && (!keep_good || good >= 0)) {
        const double *previous = output + (keep_good ? good : k - 1) * out_size;
        if (extrapolate == 3 && k > 3) {
          const double *before = output + (k - 2) * out_size, *second = output + (k - 3) * out_size,
                       *first = output + (k - 4) * out_size;
          for (casadi_int i = 0; i < n_z; ++i)
            guess[i] = 4.0 * previous[out_off[0] + i] - 6.0 * before[out_off[0] + i] + 4.0 * second[out_off[0] + i]
                       - first[out_off[0] + i];
        } else if (extrapolate >= 2 && k > 2) {
          const double *before = output + (k - 2) * out_size, *first = output + (k - 3) * out_size;
          for (casadi_int i = 0; i < n_z; ++i)
            guess[i] = 3.0 * previous[out_off[0] + i] - 3.0 * before[out_off[0] + i] + first[out_off[0] + i];
        } else if (extrapolate && k > 1) {
          const double *before = output + (k - 2) * out_size;
          for (casadi_int i = 0; i < n_z; ++i) guess[i] = 2.0 * previous[out_off[0] + i] - before[out_off[0] + i];
        } else {
          memcpy(guess, previous + out_off[0], sizeof(double) * n_z);
        }
        memcpy(carried, previous + out_off[3], sizeof(double) * n_j);
        arg[n_in - 2] = guess;
        arg[n_in - 1] = carried;
      }
      for (casadi_int i = 0; i < n_out; ++i) res[i] = out + out_off[i];
      struct timespec t0, t1;
      clock_gettime(clock, &t0);
      int status = eval(arg, res, iw, w, mem);
      clock_gettime(clock, &t1);
      if (status) { fprintf(stderr, "evaluation failed at record %ld\n", k); return 2; }
      times[rep * S + k] = (t1.tv_sec - t0.tv_sec) * 1e6 + (t1.tv_nsec - t0.tv_nsec) * 1e-3;
      if (out[flag] > 0.5) { ++converged; good = k; }
    }
  }
  FILE *g = fopen(argv[5], "wb");
  if (!g) { perror(argv[5]); return 2; }
  fwrite(output, sizeof(double), S * out_size, g);
  fclose(g);
  long n = S * repeats;
  if (argc == 9) {
    FILE *t = fopen(argv[8], "wb");
    if (!t) { perror(argv[8]); return 2; }
    fwrite(times, sizeof(double), n, t);
    fclose(t);
  }
  double sum = 0.0;
  for (long i = 0; i < n; ++i) sum += times[i];
  qsort(times, n, sizeof(double), compare);
  double median = n % 2 ? times[n / 2] : 0.5 * (times[n / 2 - 1] + times[n / 2]);
  printf("{\"median_us\": %.4f, \"mean_us\": %.4f, \"min_us\": %.4f, \"p99_us\": %.4f, \"p999_us\": %.4f, "
         "\"max_us\": %.4f, \"calls\": %ld, \"converged\": %ld, \"records\": %ld}\n",
         median, sum / n, times[0], times[rank(n, 0.99)], times[rank(n, 0.999)], times[n - 1], n, converged, S);
  ((release_t)symbol(lib, fname, "_release"))(mem);
  return 0;
}
