"""Networks: the peephole LSTM, and (to come) the language/action VAEs, PRAE, PVAE and PVAE-BERT."""
