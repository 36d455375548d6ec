"""The DSP side of the loop as code: the program the target runs, its fixed-point
scaling, generated C, and what quantisation does to the loop.

* :mod:`.network` — the DSP blocks of the loop's description as rows of accumulations
  (coupled-form sections), the structure every precision implements;
* :mod:`.scaling` — per-row bounds from L1 / L-infinity norms, open loop from the ADC
  range and, for rows that integrate, closed loop up to the largest sinusoidal rate
  and excitation without DAC saturation;
* :mod:`.arithmetic` — the precisions (float64, float32, Q31, Q15 and any word length),
  Q formats, coefficient quantisation and the accumulator shifts;
* :mod:`.codegen` — C99 source and header for one precision;
* :mod:`.compiled` — the generated code compiled with the system C compiler and run
  in closed loop with the sampled plant;
* :mod:`.bounds` — the error of an implementation against the model: coefficient
  quantisation through the loop, plus roundoff bounded through the loop;
* :mod:`.wordlength` — closed-loop poles, decoupling and noise floor against word length.
"""
