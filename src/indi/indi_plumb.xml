<?xml version="1.0" encoding="UTF-8"?>
<!-- Lists indi_plumb in KStars/Ekos under Telescopes: copy to /usr/share/indi/ (docs/indi.md). -->
<driversList>
  <devGroup group="Telescopes">
    <device label="Plumb" manufacturer="plumb">
      <driver name="Plumb">indi_plumb</driver>
      <version>0.1</version>
    </device>
  </devGroup>
</driversList>
