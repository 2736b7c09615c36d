"""gt's command-line tools over the chapters and the unit floor: ``gt-ssi`` (`ssi`), ``gt-bag`` (`bag`),
``gt-import`` (`import_table`) and ``gt-valve-health`` (`valve_health`). Each module's ``main`` is the
console entry point; nothing here is imported by the chapters."""
