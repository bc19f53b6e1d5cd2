/* Included before fmi2.c in a fused FMU (fused_fmi2.c): the FMI layer's calls into the
 * runtime core that must act on all components go to the composite layer instead.
 * cosim.export.fused checks after compiling that fmi2.c calls no other rt_ function than
 * these and the generic ones listed there (GENERIC_RT_SYMBOLS). */
#define rt_alloc_arrays cx_alloc_arrays
#define rt_free_arrays cx_free_arrays
#define rt_set_defaults cx_set_defaults
#define rt_ensure_x0 cx_ensure_x0
#define rt_check_parameters cx_check_parameters
#define rt_derivatives cx_derivatives
#define rt_outputs cx_outputs
#define rt_get_real cx_get_real
#define rt_do_step cx_do_step
#define rt_state_read cx_state_read
