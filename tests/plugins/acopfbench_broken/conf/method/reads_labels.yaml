name: reads_labels
