const long long int ${function}_sizes[${size_count}] = {${sizes}};

/* ${name}(${inputs}) -> (${outputs}): ${doc} */
int ${function}(long long int n, const double* const* arg, const long long int* ld_arg, double* const* res, const long long int* ld_res) {
${pointers}
  long long int i;
  PROSTHESIS_SOA_SIMD
  for (i = 0; i < n; ++i) {
${work}
${body}
  }
  return 0;
}
