${header}#include "prosthesis_model.h"
${casadi_code}
