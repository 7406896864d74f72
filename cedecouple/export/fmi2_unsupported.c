/* The FMI 2.0 functions this FMU has nothing for: the Integer, Boolean and String
 * getters and setters (the model has no such variables) and the FMU state, serialization
 * and directional derivatives (declared unsupported in modelDescription.xml). Each is
 * refused with a logged message naming it, after the state-table CHECK.
 * Inserted into fmu.c by the exporter. */

/* the model has no Integer, Boolean or String variables */
#define NO_VARIABLES(fn, call, type)                                                        \
    CDC_EXPORT fmi2Status fn(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, \
                             type) {                                                        \
        Instance* c = (Instance*)comp;                                                      \
        (void)value;                                                                        \
        CHECK(call);                                                                        \
        if (nvr == 0) return fmi2OK;                                                        \
        return refuse(c, #fn ": unknown value reference %u (the model has no variables of " \
                      "this type)", vr[0]);                                                 \
    }
NO_VARIABLES(fmi2GetInteger, CALL_GET_INTEGER, fmi2Integer value[])
NO_VARIABLES(fmi2GetBoolean, CALL_GET_BOOLEAN, fmi2Boolean value[])
NO_VARIABLES(fmi2GetString, CALL_GET_STRING, fmi2String value[])
NO_VARIABLES(fmi2SetInteger, CALL_SET_INTEGER, const fmi2Integer value[])
NO_VARIABLES(fmi2SetBoolean, CALL_SET_BOOLEAN, const fmi2Boolean value[])
NO_VARIABLES(fmi2SetString, CALL_SET_STRING, const fmi2String value[])

/* not supported (canGetAndSetFMUstate, canSerializeFMUstate and
   providesDirectionalDerivative are false in modelDescription.xml) */
static fmi2Status unsupported(fmi2Component comp, Call f) {
    Instance* c = (Instance*)comp;
    CHECK(f);
    return refuse(c, "%s: not supported by this FMU (see its modelDescription.xml)", CALLS[f].name);
}
CDC_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* s) {
    (void)s; return unsupported(c, CALL_GET_FMU_STATE);
}
CDC_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    (void)s; return unsupported(c, CALL_SET_FMU_STATE);
}
CDC_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* s) {
    (void)s; return unsupported(c, CALL_FREE_FMU_STATE);
}
CDC_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t* n) {
    (void)s; (void)n; return unsupported(c, CALL_STATE_SIZE);
}
CDC_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s; (void)b; (void)n; return unsupported(c, CALL_SERIALIZE);
}
CDC_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                              fmi2FMUstate* s) {
    (void)b; (void)n; (void)s; return unsupported(c, CALL_DESERIALIZE);
}
CDC_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c,
                                                   const fmi2ValueReference vu[], size_t nu,
                                                   const fmi2ValueReference vk[], size_t nk,
                                                   const fmi2Real dvk[], fmi2Real dvu[]) {
    (void)vu; (void)nu; (void)vk; (void)nk; (void)dvk; (void)dvu;
    return unsupported(c, CALL_DIRECTIONAL);
}
