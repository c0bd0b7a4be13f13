"""The files a new project starts from (``pvae init``): ``params.yaml`` is the study's own, byte for byte (tested)."""
