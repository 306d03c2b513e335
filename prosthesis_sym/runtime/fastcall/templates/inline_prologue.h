/* inline_prologue.h: the generated source itself, included so that the compiler may inline the generated
 * function into the batch loop (batch.py's inline driver; extern_prologue.h is the other one). */
#include "${source}"
