"""Networks: the peephole LSTM (eager and fused C++), the losses, PRAE, PVAE and PVAE-BERT (with its BERT encoder)."""
