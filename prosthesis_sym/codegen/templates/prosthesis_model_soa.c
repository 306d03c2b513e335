${header}#include "prosthesis_model_soa.h"
#include <math.h>

/* Empty, or the driver's "omp simd" (compiled with -DPROSTHESIS_SOA_VECTORIZE -fopenmp-simd). */
#ifdef PROSTHESIS_SOA_VECTORIZE
#define PROSTHESIS_SOA_SIMD _Pragma("omp simd")
#else
#define PROSTHESIS_SOA_SIMD
#endif

/* The elementary functions; a driver may define SOA_SIN etc. before including this file. */
#ifndef SOA_SIN
#define SOA_SIN sin
#endif
#ifndef SOA_COS
#define SOA_COS cos
#endif
#ifndef SOA_TAN
#define SOA_TAN tan
#endif
#ifndef SOA_ASIN
#define SOA_ASIN asin
#endif
#ifndef SOA_ACOS
#define SOA_ACOS acos
#endif
#ifndef SOA_ATAN
#define SOA_ATAN atan
#endif
#ifndef SOA_EXP
#define SOA_EXP exp
#endif
#ifndef SOA_LOG
#define SOA_LOG log
#endif
#ifndef SOA_SQRT
#define SOA_SQRT sqrt
#endif
#ifndef SOA_FABS
#define SOA_FABS fabs
#endif
#ifndef SOA_SINH
#define SOA_SINH sinh
#endif
#ifndef SOA_COSH
#define SOA_COSH cosh
#endif
#ifndef SOA_TANH
#define SOA_TANH tanh
#endif
#ifndef SOA_ASINH
#define SOA_ASINH asinh
#endif
#ifndef SOA_ACOSH
#define SOA_ACOSH acosh
#endif
#ifndef SOA_ATANH
#define SOA_ATANH atanh
#endif
#ifndef SOA_ERF
#define SOA_ERF erf
#endif
#ifndef SOA_FLOOR
#define SOA_FLOOR floor
#endif
#ifndef SOA_CEIL
#define SOA_CEIL ceil
#endif
#ifndef SOA_POW
#define SOA_POW pow
#endif
#ifndef SOA_ATAN2
#define SOA_ATAN2 atan2
#endif
#ifndef SOA_FMIN
#define SOA_FMIN fmin
#endif
#ifndef SOA_FMAX
#define SOA_FMAX fmax
#endif
#ifndef SOA_FMOD
#define SOA_FMOD fmod
#endif
#ifndef SOA_COPYSIGN
#define SOA_COPYSIGN copysign
#endif

${definitions}
