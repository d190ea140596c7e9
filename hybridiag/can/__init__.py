"""The CAN protocol: J1939 ids (:mod:`.j1939`), frame arrays (:mod:`.frames`), the DBC
codec and its C table (:mod:`.codec`, :mod:`.matrix`), DM1/BAM (:mod:`.dm1`), opening a
python-can bus (:mod:`.bus`), the C sampler's Python face (:mod:`.sampler`) and the DBC
generator (:mod:`.dbcgen`)."""
