"""The compiled CCLIK step (extension module ``_cclik``); use it through :mod:`kagami.retarget.native`."""
