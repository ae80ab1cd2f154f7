"""facetalk's talking-face corpus: TTS speech with engine-exact phone timings, ARKit motion from
the phone animator (``facetalk animate --phones``), sox augmentation, a VOCASET-like layout.

Build: ``python -m training.corpus.build --hours 3 --seed 1 --out training/out/corpus``.
"""
