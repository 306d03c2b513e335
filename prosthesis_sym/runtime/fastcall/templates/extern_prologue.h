/* extern_prologue.h: what a batch driver that is not inlined needs of the generated source (its types and the
 * declaration of ${function}); the function itself is resolved from the already loaded compiled library.
 * A template rendered by prosthesis_sym.runtime.fastcall (batch.py) into the include line of batch.c. */
#include <stddef.h>
#define casadi_real double
#define casadi_int long long int
#define CASADI_SYMBOL_EXPORT
int ${function}(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
