/* ${name}(${inputs}) -> (${outputs}) at n points; ${function}_sizes: n_in, n_out, then the
 * dense size of each input and output. */
int ${function}(long long int n, const double* const* arg, const long long int* ld_arg, double* const* res, const long long int* ld_res);
extern const long long int ${function}_sizes[${size_count}];
