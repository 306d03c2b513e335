${header}#ifndef PROSTHESIS_MODEL_SOA_H
#define PROSTHESIS_MODEL_SOA_H

${declarations}

#endif /* PROSTHESIS_MODEL_SOA_H */
