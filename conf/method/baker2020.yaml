name: baker2020
# output sigmoid mapped onto: labels = [Pmin, Pmax] / [Vmin, Vmax] within the training labels'
# range +-10 % (default); bounds = the variables' bounds (Baker 2020, the paper's baseline)
output_map: labels
