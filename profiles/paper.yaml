# The paper's configuration as far as it states one, at this study's budget (`pvae profile paper` for
# the `dvc exp run` command): the language reconstruction weighted as the other losses (alpha 1; the
# loss is 1 language + 1 action + 2 binding + 1 KL), PVAE-BERT's pretrained encoder fine-tuned whole,
# and no filler words; every encoder reads its input backwards (as params.yaml's already do, except the
# regular-CAE PVAE's), from every layer's final state, as the reference code does. The paper's 20,000 / 40,000
# steps at lr 1e-4 are not this budget; the steps here are params.yaml's, so the profile differs from
# our defaults only in what the paper chose.
model: {alpha: 1.0, reverse_input: true}
methods: {pvae-regular: {reverse_input: true}}
bert: {freeze_layers: 0, fillers: false}
