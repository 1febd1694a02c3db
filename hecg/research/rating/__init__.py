"""Rating campaigns: blinded judgments of the transitions chosen at decision points.

A campaign (:mod:`~hecg.research.rating.campaign`) samples decision points of recorded
sessions, stratified by method, and writes them as items that name no method
(:mod:`~hecg.research.rating.items`); raters append their verdicts to their own files
(:mod:`~hecg.research.rating.ratings_file`), by hand in the workbench or by stated rules
(:mod:`~hecg.research.rating.scripted`); the report (:mod:`~hecg.research.rating.report`)
gives each method's semantic consistency (paper section 4, Tables 4-5) and the agreement
between raters (:mod:`~hecg.research.rating.agreement`).
"""
