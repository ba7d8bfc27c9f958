# Load -> full primal point and multipliers (x, lam_g, lam_x), IPOPT warm-started from it
# (acopfbench/learning/methods/regression_pd.py). dual: false predicts x only (near-optimum options).
name: regression_pd
dual: true
regressor: ridge        # ridge (PCA + ridge) | mlp (the model group's MLP)
alpha: null             # ridge penalty relative to the largest squared singular value; null: validation
n_components: null      # principal components of the loads kept; null: all
start_options: tuned    # tuned | warm | near | default (methods/regression_pd.py START_PRESETS)
