"""System identification: excitation signals, datasets, NNARX models, training, validation.

Nothing is implemented here yet; the NNARX pipeline arrives with the pneumatic-servo study.
"""
